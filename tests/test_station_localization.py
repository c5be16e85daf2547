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


def test_in_localisation_mode_the_page_says_so_and_a_set_pose_drag_moves_the_estimate_without_drawing_the_jump(tmp_path):
    from spider_eval.station_harness import browser, open_panel

    args = argparse.Namespace(map=WORLDS_DIR / "office.yaml", initial_pose="3.0,4.0,0.0", global_=False)
    with running_station(tmp_path, world="office", map_args=args) as (station, session, probe, base), browser() as b:
        est = session.estimator
        page = open_panel(b, base, station.token)
        page.wait_for_function("station.map.img && station.last.state.localization", timeout=30000)
        # the page names the mode: the button gates the localiser's scans, no SLAM counters, no matcher grids
        assert page.locator("#mapping").inner_text() == "pause localisation"
        status = page.locator("#status").inner_text()
        assert "localising" in status and "mapping on" not in status and "loop closures" not in status
        assert "localising on a saved map" in page.locator("#mode-badge").inner_text()
        assert page.locator("#slam-msg").is_visible() and "AMCL" in page.locator("#slam-msg").inner_text()
        assert page.locator("#legend-particles").is_visible()
        page.click("#mapping")
        page.wait_for_function("document.getElementById('status').textContent.includes('PAUSED')", timeout=10000)
        assert not session.stream.latest.mapping and page.locator("#mapping").inner_text() == "resume localisation"
        page.click("#mapping")
        page.wait_for_function("station.last.state.mapping", timeout=10000)
        # shift-drag on the map (RViz's 2D pose estimate): from the true position along the true heading
        truth = np.asarray(session.robot.true_pose())
        assert est.latest is not None and _error_m(est, truth[:2]) > 0.8  # told 2.2 m off; the filter has not found it
        segments = page.evaluate("station.map.trail.length")
        a = page.evaluate(f"station.map.worldToClient({truth[0]}, {truth[1]})")
        z = page.evaluate(f"station.map.worldToClient({truth[0] + 0.6 * math.cos(truth[2])}, {truth[1] + 0.6 * math.sin(truth[2])})")
        page.keyboard.down("Shift")
        page.mouse.move(a["x"], a["y"])
        page.mouse.down()
        page.mouse.move(z["x"], z["y"], steps=6)
        page.mouse.up()
        page.keyboard.up("Shift")
        assert "pose estimate sent" in page.locator("#map-msg").inner_text()
        end = time.monotonic() + 15.0
        while time.monotonic() < end and _error_m(est, truth[:2]) > 0.25:
            time.sleep(0.1)
        assert _error_m(est, truth[:2]) < 0.25
        # the jump starts a new trail segment (on the page and in the server's history): it is not drawn as a path
        page.wait_for_function(f"station.map.trail.length > {segments}", timeout=10000)
        trail = page.evaluate("station.map.trail")
        jump_m = station.history.view()["jump_m"]
        assert all(float(np.max(np.hypot(*np.diff(np.asarray(s), axis=0).T))) <= jump_m for s in trail if len(s) > 1)
        assert station.history.view()["jumps"] >= 1
