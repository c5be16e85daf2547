"""Lidar mode from the panel (needs the backends' set_lidar_mode / lidar_mode, spider.robot.hal.LidarModeControl):
a faster scan rate gives fewer samples per revolution in the sim, a 180 deg sector gives scans only
in that sector, and SLAM keeps tracking on the sector scans."""

from __future__ import annotations

import math
import time

import numpy as np

import se2

from spider_eval.station_harness import browser, open_panel, running_station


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
        # 12 Hz passes the panel's check (1-15 Hz, any RPLidar) but the sim's A1 turns 2-10 Hz: refused, said and counted
        page.locator("#lidar-rate").scroll_into_view_if_needed()
        page.fill("#lidar-rate", "12")
        page.click("#lidar-apply")
        page.wait_for_function("document.getElementById('lidar-mode').textContent.includes('refused')", timeout=10000)
        assert session.robot.lidar_mode().samples_per_rev == before
        page.wait_for_function("document.getElementById('status').innerText.includes('refused 1')", timeout=10000)  # redrawn at <= 10 Hz
        page.fill("#lidar-rate", "10")
        page.click("#lidar-apply")
        page.wait_for_function("document.getElementById('lidar-mode').textContent.includes('10.0 Hz')", timeout=10000)
        # the later accepted request clears the refusal; the count stays
        text = page.locator("#lidar-mode").inner_text()
        assert "last request refused" not in text and "1 refused so far" in text, text
        # the status text is redrawn at most 10 Hz: wait for it to catch up with the mode line
        page.wait_for_function("document.getElementById('status').innerText.includes('last accepted')", timeout=10000)
        assert "refused 1" in page.locator("#status").inner_text()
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
        # SLAM keeps tracking on the sector scans, to the few cm it holds in step (tests/test_lidar_mode.py; the
        # straight-walk test below says why this walk once drifted 0.16-0.45 m)
        assert err < 0.05, err



class TruthAndScans:
    """Inline observer: the sim's true pose every tick and the size of every scan."""

    def __init__(self) -> None:
        self.t, self.pose, self.scan_sizes = [], [], []

    def publish(self, snap) -> None:
        self.t.append(snap.t)
        self.pose.append(np.array(snap.truth.pose, dtype=float))
        self.scan_sizes += [len(e.scan.angles) for e in snap.scans]

    def close(self) -> None:
        pass


def test_slam_holds_a_straight_walk_down_the_room_on_a_front_half_sector_with_the_loops_odometry_covariance(tmp_path):
    """The browser test's walk without the browser: in step (sim pace, deterministic), through the loop,
    which gives SLAM the covariance of the odometry increment (here: a search window half the default).
    Looking down the room through the front half, the correlative lattice's best cell lies 0.10-0.15 m
    behind the truth (the side walls ahead are seen at grazing angles); the refinement, pulled to the
    odometry prediction, came back to the truth but was thrown away as a 'slide' for moving more than
    one (halved) window from that cell: SLAM lagged 0.35-0.45 m over this 0.6 m walk."""
    from spider.session import session as sessions
    from spider.session.options import RunOptions

    commands = tmp_path / "walk.txt"
    commands.write_text("0 power_on\n2 forward 0.1\n8 stop\n9 stop\n")
    session = sessions.build(RunOptions(world="room", commands=commands, out=tmp_path / "run", progress=False))
    session.robot.set_lidar_mode(None, (-math.pi / 2, math.pi / 2))
    seen = session.stream.attach(TruthAndScans())
    session.run()
    stamps, poses = session.estimator.trajectory()
    assert len(stamps) > 40 and max(seen.scan_sizes) <= 181  # only the front half reached SLAM
    t, truth = np.array(seen.t), np.array(seen.pose)
    assert np.hypot(*(truth[-1, :2] - truth[0, :2])) > 0.5  # about 0.6 m straight ahead
    at = truth[np.clip(np.searchsorted(t, stamps), 0, len(t) - 1)]  # truth at the tick a scan ended in
    err = np.hypot(*(poses[:, :2] - at[:, :2]).T)
    assert err.max() <= 0.05, err.max()
