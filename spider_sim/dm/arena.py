"""The spider's arenas: the plain floor of spider_sim/scene.py, or a world's floor and walls (spider_sim/worlds/world.py).

Built with the same MjSpec functions as SimRobot's scene, written out and read back by
``dm_control.mjcf``; the physics options (2 ms step, implicitfast, CG, islands off) are the spider
model's, set here because in composer the arena is the root model.
"""

from __future__ import annotations

import mujoco
from dm_control import composer, mjcf

from spider_sim import spider_model
from spider_sim.scene import MIDPHASE_MIN_WORLD_GEOMS, add_plain_floor


class SpiderArena(composer.Arena):
    """A flat floor, or ``world`` (a built-in world name, a map YAML or a World) with its walls."""

    def _build(self, world=None, name: str | None = None, wall_height_m: float = 0.5):
        spec = mujoco.MjSpec()
        spec.compiler.degree = False
        spec.option.timestep = spider_model.TIMESTEP_S
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.solver = spider_model.SOLVER
        spec.option.disableflags = spider_model.DISABLE_FLAGS
        if world is None:
            add_plain_floor(spec)
            self.spawn = (0.0, 0.0, 0.0)
        else:
            from spider_sim.worlds.world import World, add_world_to_spec, load_world

            world = world if isinstance(world, World) else load_world(world)
            add_world_to_spec(spec, world, wall_height_m=wall_height_m)
            self.spawn = tuple(float(v) for v in world.spawn)
        if len(spec.worldbody.geoms) < MIDPHASE_MIN_WORLD_GEOMS:  # as SimRobot's scene (spider_sim/scene.py)
            spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
        spec.modelname = name or ("floor" if world is None else world.name)
        self._mjcf_root = mjcf.from_xml_string(spec.to_xml())
        self._mjcf_root.option.timestep = spider_model.TIMESTEP_S  # to_xml leaves MuJoCo's default out
        self._mjcf_root.visual.map.znear = 0.01  # the spider is 0.3 m long: a near clip for close cameras

    @property
    def ground_geoms(self):
        return tuple(self._mjcf_root.worldbody.find_all("geom"))
