"""--record FILE.mcap: the loop's state stream as an MCAP file of ROS 2 messages (Foxglove, rosbag2).

An observer of the loop's ``StateStream``: ``publish(snap)`` turns each ``Snapshot`` into ROS 2
messages (no ROS install): the MCAP container by ``mcap``'s writer (profile ros2, zstd chunks),
the ``ros2msg`` schema texts from spider/observers/ros2_schemas.py, the CDR bytes by ``rosbags``' generated
serialisers. Why rosbags for CDR: ``mcap_ros2``'s encoder packs every array element in Python
(a 360-sample LaserScan ~2 ms, a 217 x 177 map ~90 ms on this machine) where rosbags copies numpy
arrays whole (~12 us, ~20 us); ``mcap_ros2``'s decoder is what reads the files back
(slam/mcap_log.py, the tests), so the two libraries check each other.

Times are robot time: a message's log time and its header stamp are nanoseconds of the robot clock
(sim time from 0 in the sim, the monotonic clock on the robot), so Foxglove shows 1970 dates. Frames follow REP 105: ``map`` (SLAM's frame, = the sim
world: SLAM starts at the spawn pose), ``odom`` (gait dead reckoning from the spawn pose),
``base_link`` (the body), ``laser`` (the lidar, fixed in base_link at the description's mount).

Topics (type; when):
  /tf_static            tf2_msgs/TFMessage       once: base_link -> laser
  /tf                   tf2_msgs/TFMessage       every tick: odom -> base_link; new SLAM pose: map -> odom
  /joint_states         sensor_msgs/JointState   every tick: the 24 joint targets [rad] (L1_coxa ... R4_tibia)
  /odom                 nav_msgs/Odometry        every tick: gait odometry, body twist from successive ticks
  /cmd_vel              geometry_msgs/Twist      on change: Walk (vx, vy, wz); Stop -> zero
  /spider/command       std_msgs/String          on change: every gait command as JSON {"command", "fields"}
  /scan                 sensor_msgs/LaserScan    every revolution (for viewers and ROS tools, approximate)
  /spider/scan_event    spider_msgs/ScanEvent    every revolution, exact (what ``spider slam`` replays)
  /slam/pose            geometry_msgs/PoseStamped  new SLAM pose (stamp = its scan's stamp), map frame
  /map                  nav_msgs/OccupancyGrid   new SLAM map, at most every ``map_period_s`` of robot time, and the last at close
  /ground_truth/pose    geometry_msgs/PoseStamped  sim only, every tick: true body pose (3D), map frame
  /spider/twin          spider_msgs/TwinStatus   with the shadow twin: its residual at most every 0.1 s of robot
                                                 time, and at once when the alarm or the diagnosis changes

Why two scan channels: a LaserScan assumes angle_min + i * angle_increment and ray times
stamp + i * time_increment, in float32. Our revolutions have per-sample angles (the RPLidar
reports each one; the sim quantises them to 1/64 deg) and per-sample times (the head sweeps
clockwise while the body moves: offsets fall with angle). /scan carries a least-squares linear
fit of both (header stamp = the fitted time of the first ray), good for display and for ROS
tools; /spider/scan_event carries the float64 arrays, the scan's exact stamp, and the odometry
pose and covariance at that stamp that the loop gave SLAM, so a replay is bit-identical.

A header is written as MCAP metadata ``spider`` (format, version, robot, world, spawn, seed,
rate_hz, lidar as JSON strings). The file is complete once ``close()`` has run; chunks are written
as they fill, so a process killed hard leaves the chunks before the last (slam/mcap_log.py reads
those; ``mcap recover`` from the mcap CLI repairs such a file for other tools).
"""

from __future__ import annotations

import dataclasses
import json
import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

import se2  # compose/relative/inverse take the scalar fast path on single poses
from spider.observers import ros2_schemas
from spider.errors import ConfigError
from spider.observers.recorder import plain
from spider.robot.hal import CONTROL_RATE_HZ

FORMAT, VERSION = "spider-mcap", 1
SCAN_EVENT_TOPIC = "/spider/scan_event"
SUFFIXES = (".mcap", ".msgpack")


@lru_cache(maxsize=1)
def _typestore() -> Any:
    """rosbags' ROS 2 types (standard ones built in) plus our ScanEvent; builds its CDR serialisers once."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for own in ("spider_msgs/ScanEvent", "spider_msgs/TwinStatus"):
        store.register(get_types_from_msg(ros2_schemas.own_definition(own), ros2_schemas.schema_name(own)))
    for name in ros2_schemas.TYPES:  # generate every serialiser now, not in the first tick that needs it
        store.get_msgdef(ros2_schemas.schema_name(name))
    return store


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def linear_layout(angles: np.ndarray, offsets: np.ndarray) -> tuple[float, float, float, float]:
    """Least-squares angle_min, angle_increment [rad], first-ray offset, time_increment [s] of a scan."""
    n = len(angles)
    if n < 2:
        a0 = float(angles[0]) if n else 0.0
        o0 = float(offsets[0]) if n else 0.0
        return a0, 0.0, o0, 0.0
    i = np.arange(n, dtype=float) - (n - 1) / 2.0  # centred sample index
    ii = float(i @ i)
    inc, t_inc = float(i @ angles) / ii, float(i @ offsets) / ii
    return float(angles.mean()) - inc * (n - 1) / 2.0, inc, float(offsets.mean()) - t_inc * (n - 1) / 2.0, t_inc


class _Messages:
    """Constructors of the rosbags message objects the recorder writes (short names, SI units)."""

    def __init__(self) -> None:
        t = _typestore().types
        self.Time, self.Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
        self.Point, self.Vector3, self.Quaternion = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
        self.Pose, self.PoseStamped = t["geometry_msgs/msg/Pose"], t["geometry_msgs/msg/PoseStamped"]
        self.Twist, self.Transform = t["geometry_msgs/msg/Twist"], t["geometry_msgs/msg/Transform"]
        self.TransformStamped, self.TFMessage = t["geometry_msgs/msg/TransformStamped"], t["tf2_msgs/msg/TFMessage"]
        self.PoseWithCovariance, self.TwistWithCovariance = t["geometry_msgs/msg/PoseWithCovariance"], t["geometry_msgs/msg/TwistWithCovariance"]
        self.Odometry, self.JointState = t["nav_msgs/msg/Odometry"], t["sensor_msgs/msg/JointState"]
        self.LaserScan, self.String = t["sensor_msgs/msg/LaserScan"], t["std_msgs/msg/String"]
        self.MapMetaData, self.OccupancyGrid = t["nav_msgs/msg/MapMetaData"], t["nav_msgs/msg/OccupancyGrid"]
        self.ScanEvent, self.TwinStatus = t["spider_msgs/msg/ScanEvent"], t["spider_msgs/msg/TwinStatus"]
        self.zero36 = np.zeros(36)

    def time(self, ns: int) -> Any:
        return self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, ns: int, frame: str) -> Any:
        return self.Header(stamp=self.time(ns), frame_id=frame)

    def yaw(self, yaw: float) -> Any:
        return self.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))

    def pose2d(self, p: Any, z: float = 0.0) -> Any:
        return self.Pose(position=self.Point(x=float(p[0]), y=float(p[1]), z=z), orientation=self.yaw(float(p[2])))

    def vec(self, v: Any) -> Any:
        return self.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def tf(self, ns: int, parent: str, child: str, xyz: Any, quat: Any) -> Any:
        return self.TransformStamped(header=self.header(ns, parent), child_frame_id=child,
                                     transform=self.Transform(translation=self.vec(xyz), rotation=quat))


class McapRecorder:
    """Writes the loop's snapshots to ``path`` (.mcap, created with its folder) as the topics above."""

    def __init__(self, path: str | Path, description: Any, world: str | None, spawn: Any, seed: int,
                 rate_hz: float = CONTROL_RATE_HZ, map_period_s: float = 5.0, chunk_size: int = 1 << 20) -> None:
        import mcap
        from mcap.writer import CompressionType, Writer

        self.m = _Messages()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._w = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library=f"spider-twin (mcap {getattr(mcap, '__version__', '?')}, rosbags CDR)")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[str, int] = {}
        lidar = description.lidar
        self._lidar = lidar
        self._mount = np.asarray(lidar.mount_m, dtype=float).reshape(3)
        self._joint_names = [f"{leg}_{j}" for leg in description.leg_names for j in ("coxa", "femur", "tibia")]
        self._map_period_s = float(map_period_s)
        self._w.add_metadata("spider", {
            "format": FORMAT, "version": str(VERSION), "robot": str(description.name), "world": world or "",
            "spawn": json.dumps(plain(np.asarray(spawn, float))), "seed": str(int(seed)), "rate_hz": repr(float(rate_hz)),
            "lidar": json.dumps({k: plain(v) for k, v in dataclasses.asdict(lidar).items()}),
        })
        self._started = False
        self._last_command: Any = None
        self._last_odom: tuple[float, np.ndarray] | None = None
        self._slam_seq = 0
        self._map_seq = 0
        self._map_t: float | None = None
        self._pending_map: tuple[float, Any] | None = None  # newest map not yet written (rate limit)
        self._odom_at: dict[float, np.ndarray] = {}  # scan stamp -> odometry at it (for map -> odom)
        self.scans = 0
        self.messages = 0
        self.closed = False

    # ---- writing ------------------------------------------------------------------------------
    def _write(self, topic: str, type_name: str, msg: Any, t_ns: int) -> None:
        """CDR-encode ``msg`` (rosbags) and add it to the MCAP channel ``topic`` (schema from ros2_schemas)."""
        channel = self._channels.get(topic)
        if channel is None:
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                schema_id = self._w.register_schema(ros2_schemas.schema_name(type_name), "ros2msg",
                                                    ros2_schemas.msgdef(type_name).encode())
                self._schemas[type_name] = schema_id
            channel = (self._w.register_channel(topic, "cdr", schema_id), ros2_schemas.schema_name(type_name))
            self._channels[topic] = channel
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        data = _typestore().serialize_cdr(msg, channel[1], little_endian=True)
        self._w.add_message(channel[0], log_time=t_ns, data=bytes(data), publish_time=t_ns, sequence=seq)
        self.messages += 1

    def publish(self, snap: Any) -> None:
        """One tick of the loop's state stream -> the messages that are due (see the module docstring)."""
        ns = _ns(snap.t)
        m = self.m
        if not self._started:
            self._started = True
            self._write("/tf_static", "tf2_msgs/TFMessage",
                        m.TFMessage(transforms=[m.tf(ns, "base_link", "laser", self._mount, m.yaw(0.0))]), ns)
        if snap.command is not None and snap.command != self._last_command:
            self._command(ns, snap.command)
            self._last_command = snap.command
        for event in snap.scans:
            self._scan(ns, event)
        self._tick(ns, snap)
        if snap.slam_pose is not None and snap.slam_seq != self._slam_seq:
            self._slam_seq = snap.slam_seq
            self._slam(ns, snap)
        if snap.map is not None and snap.map_seq != self._map_seq:
            self._map_seq = snap.map_seq
            self._pending_map = (snap.t, snap.map)
        if self._pending_map is not None and (self._map_t is None or snap.t - self._map_t >= self._map_period_s - 1e-9):
            self._write_map(ns)
        twin = getattr(snap, "twin", None)
        if twin is not None:
            self._twin(ns, snap.t, twin, (getattr(snap, "status", None) or {}).get("adapted") or [])

    def _twin(self, ns: int, t: float, twin: dict, adapted: list) -> None:
        """/spider/twin: the residual at most every 0.1 s; an alarm, a diagnosis or an offer taken as soon as it changes.
        ``adapted``: the offers the loop took (``status["adapted"]``, --adapt)."""
        alarm, diag = twin.get("alarm"), twin.get("diagnosis")
        key = (None if alarm is None else (alarm["t_s"], alarm["kind"]), None if diag is None else (diag.get("t_s"), diag.get("state")),
               len(adapted))
        last_t, last_key = getattr(self, "_twin_last", (None, None))
        if last_t is not None and t - last_t < 0.1 - 1e-9 and key == last_key:
            return
        self._twin_last = (t, key)
        res = twin.get("residual") or {}
        ranked = (diag or {}).get("ranked") or []
        off = (diag or {}).get("offer") or {}
        state = "" if diag is None else str(diag.get("state", "done"))
        self._write("/spider/twin", "spider_msgs/TwinStatus", self.m.TwinStatus(
            header=self.m.header(ns, "map"), has_residual=bool(res),
            **{k: float(res.get(k, 0.0)) for k in ("span_s", "translation_m", "heading_rad", "along_m", "lateral_m",
                                                   "translation_per_m", "heading_per_s", "pred_m")},
            alarm=alarm is not None, alarm_kind="" if alarm is None else alarm["kind"],
            alarm_t_s=0.0 if alarm is None else float(alarm["t_s"]), alarm_detail="" if alarm is None else alarm["detail"],
            diagnosis_state=state, diagnosis=[str(r["fault"]) for r in ranked],
            diagnosis_p=np.array([float(r["p"]) for r in ranked], dtype=float),
            offer=str(off.get("action", "")), offer_leg=str(off.get("leg", "")), offer_p=float(off.get("p", 0.0)),
            offer_taken=bool(off) and any(a.get("leg") == off.get("leg") for a in adapted)), ns)

    def _command(self, ns: int, command: Any) -> None:
        m = self.m
        name = type(command).__name__
        fields = {k: plain(v) for k, v in dataclasses.asdict(command).items()} if dataclasses.is_dataclass(command) else {}
        self._write("/spider/command", "std_msgs/String", m.String(data=json.dumps({"command": name, "fields": fields})), ns)
        if name in ("Walk", "Stop"):
            v = (fields.get("vx", 0.0), fields.get("vy", 0.0), fields.get("wz", 0.0))
            self._write("/cmd_vel", "geometry_msgs/Twist", m.Twist(linear=m.vec((v[0], v[1], 0.0)), angular=m.vec((0.0, 0.0, v[2]))), ns)

    def _tick(self, ns: int, snap: Any) -> None:
        m = self.m
        self._write("/joint_states", "sensor_msgs/JointState", m.JointState(
            header=m.header(ns, ""), name=self._joint_names, position=np.asarray(snap.q, dtype=float).ravel(),
            velocity=np.zeros(0), effort=np.zeros(0)), ns)
        odom = np.asarray(snap.odom, dtype=float)
        twist = np.zeros(3)
        if self._last_odom is not None and snap.t > self._last_odom[0]:
            twist = se2.relative(self._last_odom[1], odom) / (snap.t - self._last_odom[0])  # body frame [m/s, m/s, rad/s]
        self._last_odom = (float(snap.t), odom)
        self._write("/odom", "nav_msgs/Odometry", m.Odometry(
            header=m.header(ns, "odom"), child_frame_id="base_link",
            pose=m.PoseWithCovariance(pose=m.pose2d(odom), covariance=m.zero36),
            twist=m.TwistWithCovariance(twist=m.Twist(linear=m.vec((twist[0], twist[1], 0.0)), angular=m.vec((0.0, 0.0, twist[2]))),
                                        covariance=m.zero36)), ns)
        self._write("/tf", "tf2_msgs/TFMessage",
                    m.TFMessage(transforms=[m.tf(ns, "odom", "base_link", (odom[0], odom[1], 0.0), m.yaw(float(odom[2])))]), ns)
        truth = getattr(snap, "truth", None)
        if truth is not None:
            pos, q = np.asarray(truth.position, float), np.asarray(truth.quat_wxyz, float)
            self._write("/ground_truth/pose", "geometry_msgs/PoseStamped", m.PoseStamped(
                header=m.header(ns, "map"),
                pose=m.Pose(position=m.Point(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                            orientation=m.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])))), ns)

    def _scan(self, ns: int, event: Any) -> None:
        m, scan, lidar = self.m, event.scan, self._lidar
        angles = np.asarray(scan.angles, dtype=float)
        ranges = np.asarray(scan.ranges, dtype=float)
        offsets = np.asarray(scan.offsets, dtype=float)
        quality = np.asarray(scan.quality, dtype=np.uint8)
        a0, inc, o0, t_inc = linear_layout(angles, offsets)
        self._write("/scan", "sensor_msgs/LaserScan", m.LaserScan(
            header=m.header(_ns(scan.stamp + o0), "laser"), angle_min=a0, angle_max=a0 + inc * max(len(angles) - 1, 0),
            angle_increment=inc, time_increment=t_inc, scan_time=1.0 / float(lidar.rate_hz),
            range_min=float(lidar.range_min_m), range_max=float(lidar.range_max_m),
            ranges=ranges.astype(np.float32), intensities=quality.astype(np.float32)), ns)
        truth = getattr(event, "truth", None)
        odom = np.asarray(event.odom, dtype=float).reshape(3)
        self._write(SCAN_EVENT_TOPIC, "spider_msgs/ScanEvent", m.ScanEvent(
            header=m.header(_ns(scan.stamp), "laser"), stamp=float(scan.stamp), angles=angles, ranges=ranges,
            offsets=offsets, quality=quality, odom=odom, odom_cov=np.asarray(event.odom_cov, dtype=float).reshape(9),
            has_truth=truth is not None, truth=np.zeros(3) if truth is None else np.asarray(truth, float).reshape(3)), ns)
        self._odom_at[float(scan.stamp)] = odom
        if len(self._odom_at) > 64:  # SLAM poses come for recent scans only
            self._odom_at.pop(next(iter(self._odom_at)))
        self.scans += 1

    def _slam(self, ns: int, snap: Any) -> None:
        m = self.m
        pose = np.asarray(snap.slam_pose, dtype=float)
        stamp = float(snap.slam_stamp) if snap.slam_stamp is not None else float(snap.t)
        self._write("/slam/pose", "geometry_msgs/PoseStamped", m.PoseStamped(header=m.header(_ns(stamp), "map"), pose=m.pose2d(pose)), ns)
        odom = self._odom_at.get(stamp)
        if odom is None:
            odom = np.asarray(snap.odom, dtype=float)
        map_odom = se2.compose(pose, se2.inverse(odom))  # map -> odom so that map -> base_link is the SLAM pose
        self._write("/tf", "tf2_msgs/TFMessage", m.TFMessage(transforms=[
            m.tf(_ns(stamp), "map", "odom", (map_odom[0], map_odom[1], 0.0), m.yaw(float(map_odom[2])))]), ns)

    def _write_map(self, ns: int) -> None:
        m = self.m
        t, grid = self._pending_map
        self._pending_map, self._map_t = None, t
        data = np.asarray(grid.data, dtype=np.int8)
        h, w = data.shape
        self._write("/map", "nav_msgs/OccupancyGrid", m.OccupancyGrid(
            header=m.header(ns, "map"),
            info=m.MapMetaData(map_load_time=m.time(ns), resolution=float(grid.resolution), width=int(w), height=int(h),
                               origin=m.pose2d([float(v) for v in grid.origin])),
            data=data.ravel()), ns)  # row-major from the lowest y, as GridMap and OccupancyGrid both are

    def close(self) -> None:
        """Write the newest map not yet written, then the MCAP summary; the file is complete after this."""
        if self.closed:
            return
        if self._pending_map is not None:
            self._write_map(_ns(self._pending_map[0]))
        self._w.finish()
        self._file.close()
        self.closed = True


class MsgpackObserver:
    """The old msgpack log (spider/observers/recorder.py) fed from the state stream: commands on change, every scan."""

    def __init__(self, recorder: Any) -> None:
        self.recorder = recorder
        self._last_command: Any = None

    def publish(self, snap: Any) -> None:
        if snap.command is not None and snap.command != self._last_command:
            self.recorder.command(snap.t, snap.command)
            self._last_command = snap.command
        for event in snap.scans:
            self.recorder.scan(event.scan, event.odom, event.odom_cov, event.truth)

    def close(self) -> None:
        self.recorder.close()


def open_recorder(path: str | Path | None, description: Any, world: str | None, spawn: Any, seed: int,
                  rate_hz: float = CONTROL_RATE_HZ) -> Any:
    """The state-stream observer that records to ``path``, chosen by suffix (.mcap or .msgpack); None -> None."""
    if path is None:
        return None
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return McapRecorder(path, description, world, spawn, seed, rate_hz)
    if suffix == ".msgpack":
        from spider.observers.recorder import MsgpackRecorder

        rec = MsgpackRecorder(path, description=description, world=world, spawn=spawn, seed=seed, rate_hz=rate_hz)
        return rec if hasattr(rec, "publish") else MsgpackObserver(rec)
    raise ConfigError(f"--record {path}: unknown recording format {suffix or '(no suffix)'!r}; "
                      f"valid: {', '.join(SUFFIXES)} (MCAP for Foxglove / ROS 2, msgpack: the older spider log)")
