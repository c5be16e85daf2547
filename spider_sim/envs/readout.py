"""What an env step reads from the twin after its physics, in one compiled call.

The foot contacts (``SimRobot.foot_contacts``), the base observation parts
(``observation.ObservationLayout``), the health test
(``reward.healthy``) and the contact stability margin (``support.contact_margin``): each is a
handful of small numpy operations, and after the physics steps every Python-level operation pays
for the caches MuJoCo just walked through, so together they cost about as much as two physics
steps. ``TwinReadout.read`` runs them as one numba call over views of the MjData cached at
construction (MjData's arrays stay where they are for its life, resets included), calling the
same compiled ``healthy_kernel`` and ``hull_margin`` the plain-Python paths use.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from spider_sim.envs.observation import ObservationLayout
from spider_sim.envs.reward import healthy_kernel
from spider_sim.envs.support import hull_margin


@numba.njit(cache=True, nogil=True)
def _read(qpos, qvel, ctrl, xmat, xipos, site_xpos, warnings, contact_geom, foot_of_geom, contacts, last_action, obs, qpos_src, qpos_dst, qvel_src,
          qvel_dst, ctrl_src, ctrl_dst, linear, contacts_at, last_at, body, root_dof, z_index, z_lo, z_hi, cos_tilt,
          bodies, weights, foot_site, feet):
    for i in range(qpos_src.size):
        obs[qpos_dst[i]] = qpos[qpos_src[i]]
    for i in range(qvel_src.size):
        obs[qvel_dst[i]] = qvel[qvel_src[i]]
    for i in range(ctrl_src.size):
        obs[ctrl_dst[i]] = ctrl[ctrl_src[i]]
    for i in range(3):  # body frame linear velocity: xmat^T qvel (xmat row-major, body -> world)
        obs[linear + i] = xmat[body, i] * qvel[root_dof] + xmat[body, 3 + i] * qvel[root_dof + 1] + xmat[body, 6 + i] * qvel[root_dof + 2]
    contacts[:] = False  # SimRobot.foot_contacts: a foot geom in any of the last step's contacts
    for c in range(contact_geom.shape[0]):
        for k in range(2):
            leg = foot_of_geom[contact_geom[c, k]]
            if leg < contacts.size:
                contacts[leg] = True
    n = 0
    for i in range(contacts.size):
        obs[contacts_at + i] = 1.0 if contacts[i] else 0.0
        if contacts[i]:
            feet[n, 0], feet[n, 1] = site_xpos[foot_site[i], 0], site_xpos[foot_site[i], 1]
            n += 1
    for i in range(last_action.size):
        obs[last_at + i] = last_action[i]
    ok = healthy_kernel(qpos, qvel, warnings, qpos[z_index], xmat[body, 8], z_lo, z_hi, cos_tilt)
    cx, cy = 0.0, 0.0
    for i in range(bodies.size):
        cx += weights[i] * xipos[bodies[i], 0]
        cy += weights[i] * xipos[bodies[i], 1]
    return ok, hull_margin(cx, cy, feet[:n])


class TwinReadout:
    """Reads the base observation, health and contact margin of one env's twin per step."""

    def __init__(self, env, layout: ObservationLayout) -> None:
        d, ids, lay = env.data, env.ids, layout
        self.env, self.layout = env, lay
        self._views = (d.qpos, d.qvel, d.ctrl, d.xmat, d.xipos, d.site_xpos, d.warning.number)
        self._index = (lay.qpos_src, lay.qpos_dst, lay.qvel_src, lay.qvel_dst, lay.ctrl_src, lay.ctrl_dst, lay.linear.start,
                       lay.contacts.start, lay.last_action.start, int(ids.body), int(ids.root_dof), int(ids.root_qpos) + 2)
        self._foot_site = np.ascontiguousarray(ids.foot_site)
        self._feet = np.zeros((8, 2))
        self._foot_of_geom = np.full(env.model.ngeom, 8)  # geom id -> leg, 8: not a foot (a missing leg has none)
        has_foot = ids.foot_geom >= 0
        self._foot_of_geom[ids.foot_geom[has_foot]] = np.flatnonzero(has_foot)
        self._data = d
        self.contacts = np.zeros(8, dtype=bool)  # the feet touching anything after the last read
        self._kernel = None

    def _args(self, contact_geom: np.ndarray, last_action: np.ndarray, obs: np.ndarray) -> tuple:
        e = self.env
        lo, hi = e._healthy_z_range
        return (*self._views, contact_geom, self._foot_of_geom, self.contacts, last_action, obs, *self._index, float(lo),
                float(hi), math.cos(e._max_tilt_rad), e._bodies, e._mass_weights, self._foot_site, self._feet)

    def _entry(self, last_action: np.ndarray):
        """The compiled overload's entry point: numba's dispatcher would resolve ~30 argument types per call,
        several times the kernel's own cost. Compiled for a strided contact array (MjData's contacts are
        strided; with 0 or 1 contact numba would call them C-contiguous: the strided form takes both)."""
        strided = np.zeros((2, 80), np.int32)[:, :2]
        args = self._args(strided, np.asarray(last_action, np.float64), np.empty(self.layout.size))
        _read(*args)  # compiles or loads the cache
        try:
            return _read.overloads[tuple(numba.typeof(a) for a in args)].entry_point
        except (AttributeError, KeyError):
            return _read

    def read(self, last_action: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """(a new full observation with the base parts written, healthy, contact stability margin [m]);
        ``contacts`` holds the feet in contact."""
        if self._kernel is None:
            self._kernel = self._entry(last_action)
        obs = np.empty(self.layout.size)
        ok, margin = self._kernel(*self._args(self._data.contact.geom, last_action, obs))
        return obs, bool(ok), float(margin)
