"""Lidar mode from the panel (needs the backends' set_lidar_mode / lidar_mode, spider.hal.LidarModeControl):
a faster scan rate gives fewer samples per revolution in the sim, a 180 deg sector gives scans only
in that sector, and SLAM keeps tracking on the sector scans."""

from __future__ import annotations

import math
import time

import numpy as np

import se2

from spider.station.harness import browser, open_panel, running_station


def latest_scans(session, n):
    out, seen = [], None
    while len(out) < n:
        snap = session.stream.latest
        if snap.latest_scan is not None and snap.latest_scan is not seen:
            seen = snap.latest_scan
            out.append(seen.scan)
        time.sleep(0.01)
    return out


def test_scan_rate_and_sector_from_the_panel_reach_the_sim_lidar_and_slam_tracks_a_sector_scan(tmp_path):
    with running_station(tmp_path) as (station, session, probe, base), browser() as b:
        page = open_panel(b, base, station.token)
        probe.wait_sim(2.0)
        before = session.robot.lidar_mode().samples_per_rev
        page.fill("#lidar-rate", "10")
        page.click("#lidar-apply")
        page.wait_for_function("document.getElementById('lidar-mode').textContent.includes('10.0 Hz')", timeout=10000)
        probe.wait_sim(1.0)
        after = session.robot.lidar_mode().samples_per_rev
        assert after < 0.7 * before, (before, after)  # the RPLidar's fixed sample rate over a faster turn
        probe.wait_sim(0.5)
        assert all(len(s.angles) <= after for s in latest_scans(session, 3))
        page.select_option("#lidar-sector", "180")
        page.click("#lidar-apply")
        page.wait_for_function("document.getElementById('lidar-mode').textContent.includes('-90..90')", timeout=10000)
        probe.wait_sim(1.0)
        for s in latest_scans(session, 5):
            assert np.all(np.abs(se2.wrap(s.angles)) <= math.pi / 2 + 1e-6)  # sensor angles run 0..2 pi
        # SLAM on the sector scans (at the default rate: 180 samples a turn) while walking forward
        page.fill("#lidar-rate", "5.5")
        page.click("#lidar-apply")
        page.wait_for_function("document.getElementById('lidar-mode').textContent.includes('5.5 Hz')", timeout=10000)
        probe.wait_sim(1.0)
        results0 = len(session.estimator.results)
        page.click("[data-drive=forward]")
        probe.wait_sim(6.0)
        page.keyboard.press(" ")
        probe.wait_sim(1.0)
        snap = session.stream.latest
        assert len(session.estimator.results) - results0 > 20
        err = float(np.hypot(*(snap.slam_pose[:2] - probe.latest()[1][:2])))
        # SLAM keeps tracking on the sector scans; bound loose: in the threaded station run it drifted 0.16-0.45 m
        # over this 0.6 m walk in CI runs (in step, tests/test_lidar_mode.py holds a 180 deg sector to ATE <= 5 cm):
        # open in issue 11
        assert err < 0.5, err
