"""MCAP recordings: a short sim run's state stream written as ROS 2 messages, read back with the
mcap library's own reader and the mcap_ros2 decoder, and replayed through SLAM by `spider slam`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from gait import commands as cmd
import se2
from slam import SlamConfig, SlamEngine
from slam.mcap_log import McapLogError, is_mcap, load_log
from slam.spider_log import load_log as load_msgpack_log
from slam.tum import read_tum
from spider.cli.main import main
from spider.robot.description import load_description
from spider.errors import ConfigError
from spider.observers.mcap_recorder import McapRecorder, open_recorder
from spider.runtime.stream import ScanEvent, Snapshot, Truth
from tests.walk_helpers import DT, make_engine

DURATION_S = 4.0
MAP_EVERY_SCANS = 8


def sim_snapshots(duration_s: float = DURATION_S, seed: int = 3) -> tuple[list[Snapshot], object, np.ndarray, SlamEngine]:
    """A short walk in the sim, turned into the loop's Snapshots (live SLAM fed every scan, as the loop does)."""
    from spider_sim.robot import SimRobot

    robot = SimRobot(world="room", seed=seed)
    spawn = np.asarray(robot.world.spawn, dtype=float)
    gait = make_engine(robot)
    robot.command_joints(gait.q)
    robot.set_servo_power(True)
    slam = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=spawn)
    snaps: list[Snapshot] = []
    t_prev, odom_prev = robot.now(), spawn.copy()
    prev_scan_odom = spawn.copy()
    slam_pose = slam_stamp = grid = None
    slam_seq = map_seq = scan_seq = 0
    t0 = robot.now()
    for k in range(int(round(duration_s / DT))):
        t = robot.now() - t0
        command = cmd.Stop() if t < 0.5 else (cmd.Walk(vx=0.06, wz=0.15) if t < 3.0 else cmd.SetPattern("ripple"))
        q = gait.step(command, DT)
        robot.command_joints(q)
        robot.sleep_until(t0 + (k + 1) * DT)
        now = robot.now()
        odom = se2.compose(spawn, gait.odometry()[0])
        events = []
        for scan in robot.scans():
            s = (scan.stamp - t_prev) / (now - t_prev)
            scan_odom = se2.compose(odom_prev, se2.relative(odom_prev, odom) * min(max(s, 0.0), 1.0))
            inc = se2.relative(prev_scan_odom, scan_odom)
            cov = np.diag([1e-4 + (0.05 * inc[0]) ** 2, 1e-4 + (0.05 * inc[1]) ** 2, 1e-4 + (0.05 * inc[2]) ** 2])
            prev_scan_odom = scan_odom
            event = ScanEvent(scan=scan, odom=scan_odom, odom_cov=cov, truth=np.asarray(robot.true_pose(), dtype=float))
            events.append(event)
            result = slam.add_scan(scan, odom_pose=event.odom, odom_cov=event.odom_cov)
            scan_seq += 1
            slam_pose, slam_stamp, slam_seq = result.pose, result.stamp, slam_seq + 1
            if scan_seq % MAP_EVERY_SCANS == 0:
                grid, map_seq = slam.occupancy_map(0.05), map_seq + 1
        position, quat = robot.true_pose_3d()
        snaps.append(Snapshot(
            t=now, tick=k, command=command, source="test", q=q, phases=gait.phases.copy(), powered=True,
            pose=odom if slam_pose is None else slam_pose, odom=odom, scans=tuple(events),
            latest_scan=events[-1] if events else None, scan_seq=scan_seq, slam_pose=slam_pose, slam_stamp=slam_stamp,
            slam_seq=slam_seq, map=grid, map_seq=map_seq,
            truth=Truth(pose=np.asarray(robot.true_pose(), float), position=np.asarray(position), quat_wxyz=np.asarray(quat))))
        t_prev, odom_prev = now, odom
    slam.finish()
    robot.close()
    return snaps, robot, spawn, slam


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Snapshot], np.ndarray, SlamEngine]:
    snaps, robot, spawn, slam = sim_snapshots()
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    rec = open_recorder(path, description=robot.description, world="room", spawn=spawn, seed=3, rate_hz=50.0)
    assert isinstance(rec, McapRecorder)
    for snap in snaps:
        rec.publish(snap)
    rec.close()
    return path, snaps, spawn, slam


def _read(path: Path) -> tuple[dict, dict[str, list]]:
    """Every message of the file with the mcap library's own reader: {topic: [(schema, log_time, decoded)]}."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert reader.get_header().profile == "ros2"
        for item in reader.iter_decoded_messages():
            assert item.channel.message_encoding == "cdr" and item.schema.encoding == "ros2msg"
            out.setdefault(item.channel.topic, []).append((item.schema.name, item.message.log_time, item.decoded_message))
    return meta, out


def _stamp(header) -> float:  # noqa: ANN001
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def test_a_sim_run_writes_ros2_topics_with_standard_schemas_counts_and_robot_time(recorded) -> None:
    path, snaps, spawn, _ = recorded
    meta, topics = _read(path)
    scans = [e for s in snaps for e in s.scans]
    ticks = len(snaps)
    slam_changes = sum(1 for i, s in enumerate(snaps) if s.slam_seq != (snaps[i - 1].slam_seq if i else 0))
    assert slam_changes >= len(scans) - 2  # one new SLAM pose per scan, in step (two in one tick: one)
    assert len(scans) >= 15  # ~5.5 Hz for 4 s
    expected = {
        "/tf_static": ("tf2_msgs/msg/TFMessage", 1),
        "/joint_states": ("sensor_msgs/msg/JointState", ticks),
        "/odom": ("nav_msgs/msg/Odometry", ticks),
        "/ground_truth/pose": ("geometry_msgs/msg/PoseStamped", ticks),
        "/scan": ("sensor_msgs/msg/LaserScan", len(scans)),
        "/spider/scan_event": ("spider_msgs/msg/ScanEvent", len(scans)),
        "/slam/pose": ("geometry_msgs/msg/PoseStamped", slam_changes),
        "/spider/command": ("std_msgs/msg/String", 3),  # Stop, Walk, SetPattern: on change only
        "/cmd_vel": ("geometry_msgs/msg/Twist", 2),  # Stop (zero) and Walk
        "/tf": ("tf2_msgs/msg/TFMessage", ticks + slam_changes),  # odom -> base_link per tick, map -> odom per SLAM pose
    }
    assert set(topics) == set(expected) | {"/map"}
    for topic, (schema, count) in expected.items():
        assert {m[0] for m in topics[topic]} == {schema}, topic
        assert len(topics[topic]) == count, topic
    # maps: the first at once, then at most one per 5 s of robot time, the newest at close
    map_snaps = [s for i, s in enumerate(snaps) if s.map is not None and (i == 0 or s.map_seq != snaps[i - 1].map_seq)]
    assert 2 <= len(topics["/map"]) <= 3 and len(map_snaps) >= 2
    last = topics["/map"][-1][2]
    grid = snaps[-1].map
    assert (last.info.width, last.info.height) == (grid.data.shape[1], grid.data.shape[0])
    np.testing.assert_array_equal(np.asarray(last.data, dtype=np.int8).reshape(grid.data.shape), grid.data)
    assert last.header.frame_id == "map" and last.info.resolution == pytest.approx(0.05)
    # robot time: the log time of a tick's messages is its snapshot's t, in ns
    log_t = np.array([m[1] for m in topics["/joint_states"]]) * 1e-9
    np.testing.assert_allclose(log_t, [s.t for s in snaps], atol=1e-9)
    np.testing.assert_allclose([_stamp(m[2].header) for m in topics["/odom"]], [s.t for s in snaps], atol=1e-9)
    # joint states: the 24 targets by name
    js = topics["/joint_states"][10][2]
    assert js.name[:3] == ["L1_coxa", "L1_femur", "L1_tibia"] and len(js.name) == 24
    np.testing.assert_array_equal(js.position, snaps[10].q.ravel())
    # frames of REP 105
    od = topics["/odom"][-1][2]
    assert (od.header.frame_id, od.child_frame_id) == ("odom", "base_link")
    np.testing.assert_allclose([od.pose.pose.position.x, od.pose.pose.position.y], snaps[-1].odom[:2])
    assert se2.wrap(math.atan2(2 * od.pose.pose.orientation.z * od.pose.pose.orientation.w,
                                     1 - 2 * od.pose.pose.orientation.z ** 2) - snaps[-1].odom[2]) == pytest.approx(0.0, abs=1e-12)
    walking = [m[2] for m, s in zip(topics["/odom"], snaps) if isinstance(s.command, cmd.Walk)]
    assert np.mean([o.twist.twist.linear.x for o in walking[-50:]]) > 0.01  # body twist forward while walking
    static = topics["/tf_static"][0][2].transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", "laser")
    desc_mount = json.loads(meta["spider"]["lidar"])["mount_m"]
    np.testing.assert_allclose([static.transform.translation.x, static.transform.translation.y, static.transform.translation.z], desc_mount)
    pairs = {(t.header.frame_id, t.child_frame_id) for m in topics["/tf"] for t in m[2].transforms}
    assert pairs == {("odom", "base_link"), ("map", "odom")}
    # map -> odom o odom -> base_link at a scan's stamp is the SLAM pose of that scan
    sp = topics["/slam/pose"][-1][2]
    mo = [t for m in topics["/tf"] for t in m[2].transforms if t.header.frame_id == "map"][-1]
    assert _stamp(mo.header) == pytest.approx(_stamp(sp.header), abs=1e-9)
    map_odom = np.array([mo.transform.translation.x, mo.transform.translation.y, 2 * math.atan2(mo.transform.rotation.z, mo.transform.rotation.w)])
    np.testing.assert_allclose(se2.compose(map_odom, scans[-1].odom)[:2], [sp.pose.position.x, sp.pose.position.y], atol=1e-9)
    # ground truth in the map frame, 3D
    gt = topics["/ground_truth/pose"][-1][2]
    assert gt.header.frame_id == "map"
    np.testing.assert_allclose([gt.pose.position.x, gt.pose.position.y, gt.pose.position.z], snaps[-1].truth.position)
    # commands
    texts = [json.loads(m[2].data) for m in topics["/spider/command"]]
    assert [c["command"] for c in texts] == ["Stop", "Walk", "SetPattern"] and texts[1]["fields"]["vx"] == 0.06
    tw = topics["/cmd_vel"][1][2]
    assert (tw.linear.x, tw.angular.z) == (0.06, 0.15)
    # header
    header = meta["spider"]
    assert header["format"] == "spider-mcap" and header["world"] == "room" and json.loads(header["spawn"]) == spawn.tolist()


def test_the_laser_scan_is_the_linear_layout_and_the_scan_event_is_exact(recorded) -> None:
    path, snaps, _, _ = recorded
    _, topics = _read(path)
    scans = [e for s in snaps for e in s.scans]
    for (_, log_ns, ls), (_, _, ev), event, tick in zip(topics["/scan"], topics["/spider/scan_event"], scans,
                                                        [s.t for s in snaps for _ in s.scans]):
        scan = event.scan
        assert log_ns == round(tick * 1e9)  # received in that tick
        assert ls.header.frame_id == ev.header.frame_id == "laser"
        n = len(scan.angles)
        i = np.arange(n)
        assert ls.angle_increment == pytest.approx(2 * math.pi / n, rel=1e-3)
        assert ls.angle_max == pytest.approx(ls.angle_min + (n - 1) * ls.angle_increment, abs=1e-6)
        # a least-squares line through the per-sample angles and times: residuals sum to zero, orthogonal to i
        resid = scan.angles - (ls.angle_min + i * ls.angle_increment)
        assert abs(resid.mean()) < 1e-6 and abs(np.mean(resid * (i - i.mean()))) < 1e-4
        assert np.max(np.abs(resid)) < np.deg2rad(1 / 64)  # within the RPLidar angle quantum of every sample
        ray_t = _stamp(ls.header) + i * ls.time_increment
        assert abs(np.mean(ray_t - (scan.stamp + scan.offsets))) < 1e-6 and ls.time_increment < 0  # clockwise head
        np.testing.assert_allclose(ls.ranges, scan.ranges, rtol=1e-6)  # float32, NaN where no return
        np.testing.assert_array_equal(ls.intensities, scan.quality.astype(float))
        # exact channel: the float64 arrays and the odometry the loop gave SLAM
        assert ev.stamp == scan.stamp
        np.testing.assert_array_equal(ev.angles, scan.angles)
        np.testing.assert_array_equal(ev.ranges, scan.ranges)
        np.testing.assert_array_equal(ev.offsets, scan.offsets)
        assert bytes(ev.quality) == scan.quality.tobytes()
        np.testing.assert_array_equal(ev.odom, event.odom)
        np.testing.assert_array_equal(np.reshape(ev.odom_cov, (3, 3)), event.odom_cov)
        assert ev.has_truth and np.array_equal(ev.truth, event.truth)


def test_replaying_the_recording_gives_the_live_slam_trajectory(recorded, tmp_path: Path) -> None:
    path, snaps, spawn, live = recorded
    assert is_mcap(path)
    header, scans = load_log(path)
    assert header["spawn"] == spawn.tolist() and header["seed"] == 3 and header["lidar"]["samples_per_rev"] > 0
    assert [s.stamp for s in scans] == [e.scan.stamp for s in snaps for e in s.scans]
    out = tmp_path / "replay"
    assert main(["slam", str(path), "--out", str(out), "--quiet"]) == 0
    stamps, poses = read_tum(out / "trajectory.tum")
    live_stamps, live_poses = live.trajectory()
    assert len(stamps) == len(live_stamps)
    # TUM text keeps ~1e-9 of a stamp; compare the engine itself to the tolerance asked for
    from slam.logs import load_scans, replay

    kind, log_scans, start = load_scans(path)
    assert kind == "mcap" and np.array_equal(start, spawn)
    engine, _ = replay(kind, log_scans, start, progress=None)
    r_stamps, r_poses = engine.trajectory()
    np.testing.assert_array_equal(r_stamps, live_stamps)
    np.testing.assert_allclose(r_poses, live_poses, atol=1e-9, rtol=0)
    np.testing.assert_allclose(poses, live_poses, atol=1e-4)  # the file: TUM precision
    # and the SLAM actually moved with the robot (not a trivially equal standing start)
    assert np.hypot(*(live_poses[-1, :2] - live_poses[0, :2])) > 0.05
    assert json.loads((out / "metrics.json").read_text())["kind"] == "mcap"


def test_a_plain_ros2_bag_replays_from_laser_scan_and_odometry(recorded, tmp_path: Path) -> None:
    """A bag without our exact channel (another robot's): /scan + /odom, odometry interpolated at each scan."""
    from mcap_ros2.writer import Writer

    from spider.observers import ros2_schemas as S

    path, snaps, _, live = recorded
    bag = tmp_path / "plain.mcap"
    with open(path, "rb") as f, open(bag, "wb") as out:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        w = Writer(out)
        schemas = {t: w.register_msgdef(S.schema_name(t), S.msgdef(t)) for t in ("sensor_msgs/LaserScan", "nav_msgs/Odometry")}
        for item in reader.iter_decoded_messages(topics=["/scan", "/odom"], log_time_order=False):
            name = "sensor_msgs/LaserScan" if item.channel.topic == "/scan" else "nav_msgs/Odometry"
            w.write_message(item.channel.topic, schemas[name], _as_dict(item.decoded_message), log_time=item.message.log_time)
        w.finish()
    header, scans = load_log(bag)
    assert header["format"] == "ros2" and header["spawn"] == [0.0, 0.0, 0.0]
    events = [e for s in snaps for e in s.scans]
    assert len(scans) == len(events)
    for s, e in zip(scans, events):
        assert np.max(np.abs(s.angles - e.scan.angles)) < np.deg2rad(1 / 64)
        assert np.array_equal(np.isnan(s.ranges), np.isnan(e.scan.ranges))
        # the per-ray times of the linear layout agree with the exact ones to a fraction of a revolution
        assert np.median(np.abs(s.stamp + s.offsets - (e.scan.stamp + e.scan.offsets))) < 0.01
        # odometry at the (fitted) stamp: within the few mm the robot moves in that time
        assert np.hypot(*(s.odom_pose[:2] - e.odom[:2])) < 0.02
    engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=scans[0].odom_pose)
    for s in scans:
        engine.add_scan(s, odom_pose=s.odom_pose)
    engine.finish()
    _, poses = engine.trajectory()
    _, live_poses = live.trajectory()
    assert np.max(np.hypot(*(poses[:, :2] - live_poses[:, :2]).T)) < 0.05  # close, not bit-identical: float32, fitted layout


def _as_dict(msg):  # noqa: ANN001, ANN202
    """A decoded mcap_ros2 message back into the dicts the writer takes."""
    if isinstance(msg, list):
        return [_as_dict(m) for m in msg]
    if hasattr(msg, "__slots__"):
        return {k: _as_dict(getattr(msg, k)) for k in msg.__slots__}
    return msg


def test_the_recorder_choice_is_by_suffix_and_a_bad_suffix_is_refused(recorded, tmp_path: Path) -> None:
    path, snaps, spawn, _ = recorded
    desc = load_description()
    rec = open_recorder(tmp_path / "run.msgpack", description=desc, world="room", spawn=spawn, seed=3)
    for snap in snaps:
        rec.publish(snap)
    rec.close()
    header, scans = load_msgpack_log(tmp_path / "run.msgpack")
    events = [e for s in snaps for e in s.scans]
    assert header["spawn"] == spawn.tolist() and len(scans) == len(events)
    np.testing.assert_array_equal(scans[-1].ranges, events[-1].scan.ranges)
    with pytest.raises(ConfigError, match=r"run\.bag.*valid: \.mcap, \.msgpack"):
        open_recorder(tmp_path / "run.bag", description=desc, world=None, spawn=spawn, seed=0)
    assert not (tmp_path / "run.bag").exists()
    assert open_recorder(None, description=desc, world=None, spawn=spawn, seed=0) is None


def test_a_cut_short_recording_replays_its_complete_chunks_and_a_foreign_file_is_refused(recorded, tmp_path: Path,
                                                                                        capsys: pytest.CaptureFixture) -> None:
    path, snaps, spawn, _ = recorded
    events = [e for s in snaps for e in s.scans]
    cut = tmp_path / "cut.mcap"
    small = tmp_path / "small.mcap"
    rec = McapRecorder(small, description=load_description(), world="room", spawn=spawn, seed=3, chunk_size=16 * 1024)
    for snap in snaps:
        rec.publish(snap)
    rec.close()
    data = small.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])  # killed hard: no footer, the last chunk half written
    header, scans = load_log(cut)
    assert header["truncated"] is True and header["spawn"] == spawn.tolist()
    assert 3 <= len(scans) < len(events)
    assert [s.stamp for s in scans] == [e.scan.stamp for e in events[: len(scans)]]
    assert main(["slam", str(cut), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert f"cut short (the recorder was not closed); replaying the {len(scans)} scans" in capsys.readouterr().err
    assert len(read_tum(tmp_path / "o" / "trajectory.tum")[0]) == len(scans)
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(data[:200])
    with pytest.raises(McapLogError, match="stub.mcap: cut short .* no complete /spider/scan_event"):
        load_log(stub)
    other = tmp_path / "other.mcap"
    other.write_bytes(b"not an mcap file at all")
    with pytest.raises(McapLogError, match="other.mcap: not an MCAP file"):
        load_log(other)
    assert main(["slam", str(other), "--out", str(tmp_path / "p"), "--quiet"]) == 2
    assert not (tmp_path / "p").exists()
