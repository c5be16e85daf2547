"""`spider station --map`: the panel's "global localisation" and "set pose" reach the localiser on a saved map."""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
from websockets.sync.client import connect

from spider.paths import WORLDS_DIR
from spider_eval.station_harness import running_station


def _pump(ws, seconds: float) -> None:
    """Keep the socket alive (pings count for the page watchdog) and drain frames for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ws.send('["ping", {}]')
        ws.recv()


def _error_m(est, xy) -> float:
    return math.hypot(*(np.asarray(est.latest.pose[:2]) - np.asarray(xy)))


def test_set_pose_and_global_localisation_from_the_panel_reach_the_localiser(tmp_path):
    # the filter is told a wrong start (2.2 m off)
    args = argparse.Namespace(map=WORLDS_DIR / "office.yaml", initial_pose="3.0,4.0,0.0", global_=False)
    with running_station(tmp_path, map_args=args) as (station, session, probe, base):
        est = session.estimator
        with connect(base.replace("http", "ws") + f"/ws?token={station.token}") as ws:
            assert json.loads(ws.recv())[0] == "hello"
            _pump(ws, 1.0)
            truth = np.asarray(session.robot.true_pose())
            assert _error_m(est, truth[:2]) > 1.5
            # "set pose" (RViz's 2D pose estimate) puts the estimate where the person says
            ws.send(json.dumps(["set_pose", {"x": float(truth[0]), "y": float(truth[1]), "yaw": float(truth[2])}]))
            end = time.monotonic() + 10.0
            while time.monotonic() < end and _error_m(est, truth[:2]) > 0.25:
                _pump(ws, 0.3)
            assert _error_m(est, truth[:2]) < 0.25
            # "global localisation" forgets the pose: the particles are spread and weighed again at once
            # (convergence from a uniform start while walking is tests/test_localization_sim.py's)
            updates, spread = est.amcl.updates, []
            original = est.amcl.pf.init_uniform
            est.amcl.pf.init_uniform = lambda n, *a, **k: (spread.append(n), original(n, *a, **k))[1]
            ws.send('["global_localize", {}]')
            end = time.monotonic() + 10.0
            while time.monotonic() < end and est.amcl.updates == updates:
                _pump(ws, 0.3)
            assert spread == [est.amcl.config.global_particles] and est.amcl.updates > updates
