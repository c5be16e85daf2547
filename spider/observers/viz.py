"""Live and recorded visualisation in Rerun, and a do-nothing viewer so the loop never branches on it.

Entity tree (one timeline, ``robot_time``; REP 103 frames, z up, logged once as static):

    world/map                    occupancy map (GridMap, RViz map colours) in the world frame
    world/truth_map              the world's raster (sim), static, faint
    world/spider                 body pose (Transform3D): sim ground truth, else the SLAM pose
    world/spider/body            body box (and the sim's other body geoms)
    world/spider/legs            leg segments: the sim's capsule geoms, or the kinematic model
    world/spider/lidar           points of the last scan (sensor frame)
    world/trajectory/slam        live SLAM estimate: one segment per new SLAM pose (accumulated by the blueprint)
    world/trajectory/slam_final  the optimised trajectory after the final optimisation (once)
    world/trajectory/truth       true trajectory (sim): one segment per scan
    plots/gait_phase             eight leg phases [0, 1)
    plots/servo_targets          the 24 joint targets [rad]
    slam/correlation_grid        correlation grid of the last match (image)
    slam/score_grid              the matcher's score grid (image)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from spider.robot.description import JOINT_NAMES, LEG_NAMES, RobotDescription
from slam.preprocess import scan_to_points


class NullViewer:
    """Stands in when no viewer is wanted: an observer that does nothing, and a no-op ``final``."""

    name = "viewer"

    def publish(self, snap: Any) -> None:
        pass

    def final(self, t: float, grid: Any, slam_poses: np.ndarray, truth_poses: np.ndarray | None) -> None:
        pass

    def close(self) -> None:
        pass


def _leg_chain(desc: RobotDescription, q: np.ndarray) -> np.ndarray:
    """Points (8, 4, 3) [m] of each leg in the body frame: coxa axis, femur axis, knee, foot."""
    heading = desc.yaw_rad + q[:, 0]
    out_dir = np.stack([np.cos(heading), np.sin(heading), np.zeros(8)], axis=1)
    up = np.array([0.0, 0.0, 1.0])
    p0 = desc.mount_m
    p1 = p0 + desc.coxa_m * out_dir
    a1, a2 = q[:, 1], q[:, 1] + q[:, 2]
    p2 = p1 + desc.femur_m * (np.cos(a1)[:, None] * out_dir + np.sin(a1)[:, None] * up)
    p3 = p2 + desc.tibia_m * (np.cos(a2)[:, None] * out_dir + np.sin(a2)[:, None] * up)
    return np.stack([p0, p1, p2, p3], axis=1)


class RerunViewer:
    """Logs the run to Rerun: ``rrd_path`` records to a file, ``spawn`` opens the viewer.

    An observer of the loop's state stream (``publish(snap)`` per tick): it logs what is new in each
    snapshot (plots and body at ``body_hz``, the new scans, the new SLAM pose and true pose as one
    more trajectory segment, the map when ``map_seq`` changes, the debug grids when ``debug_seq``
    changes) and never asks the pose estimator for anything. ``robot``: the sim backend, to draw
    its leg capsules; otherwise the legs are the kinematic model at the joint targets.
    """

    name = "viewer"

    def __init__(self, description: RobotDescription, rrd_path: str | Path | None = None, spawn: bool = False,
                 app_id: str = "spider", body_hz: float = 10.0, flush_s: float = 1.0, truth_grid: Any = None,
                 robot: Any = None) -> None:
        import rerun as rr

        self.rr = rr
        self.desc = description
        self.robot = robot
        self._closed = False
        rr.init(app_id, spawn=False)
        if rrd_path is not None:
            rr.save(str(rrd_path))
        elif spawn:
            _spawn_viewer(rr)
        self._body_period = 1.0 / body_hz
        self._next_body = -np.inf
        self._flush_s = flush_s
        self._map_seq = self._debug_seq = self._slam_seq = 0
        self._last_slam: np.ndarray | None = None
        self._last_truth: np.ndarray | None = None
        self._plot_t: list[float] = []
        self._plot_phase: list[np.ndarray] = []
        self._plot_q: list[np.ndarray] = []
        self._body_t: list[float] = []
        self._body_pos: list[np.ndarray] = []
        self._body_quat: list[np.ndarray] = []
        self._legs: list[dict] = []
        self._scan_t: list[float] = []
        self._scan_pts: list[np.ndarray] = []
        self._segments: dict[str, tuple[list[float], list[np.ndarray]]] = {"slam": ([], []), "truth": ([], [])}
        rr.send_blueprint(_blueprint())
        rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rr.log("plots/gait_phase", rr.SeriesLines(names=list(LEG_NAMES)), static=True)
        rr.log("plots/servo_targets", rr.SeriesLines(names=[f"{leg}/{j}" for leg in LEG_NAMES for j in JOINT_NAMES]), static=True)
        rr.log("world/spider/body", rr.Boxes3D(half_sizes=[description.body_size_m / 2], colors=[(70, 90, 120)]), static=True)
        self._static_styles()
        if truth_grid is not None:
            self._log_grid("world/truth_map", truth_grid, static=True, opacity=0.3)

    def _static_styles(self) -> None:
        """Colours and sizes once, as static components; the per-tick columns carry only the data."""
        rr = self.rr
        leg = (200, 160, 60)
        rr.log("world/spider/legs", rr.Capsules3D.from_fields(colors=[leg]), static=True)
        rr.log("world/spider/legs", rr.LineStrips3D.from_fields(colors=[leg], radii=[0.008]), static=True)
        rr.log("world/spider/lidar", rr.Points3D.from_fields(colors=[(230, 40, 40)], radii=[0.01]), static=True)
        rr.log("world/trajectory/slam", rr.LineStrips3D.from_fields(colors=[(40, 120, 230)], radii=[0.01]), static=True)
        rr.log("world/trajectory/truth", rr.LineStrips3D.from_fields(colors=[(40, 180, 60)], radii=[0.01]), static=True)

    # per snapshot (buffered: one send_columns per entity and second of robot time) -------------
    def publish(self, snap: Any) -> None:
        """One snapshot of the stream (spider.runtime.stream.Snapshot)."""
        t = snap.t
        self._plot_t.append(t)
        self._plot_phase.append(snap.phases)
        self._plot_q.append(np.asarray(snap.q, float).reshape(24))
        if t + 1e-9 >= self._next_body:
            self._next_body = t + self._body_period
            self._body(snap)
        for event in snap.scans:
            pts = scan_to_points(event.scan.angles, event.scan.ranges, min_range_m=0.0, max_range_m=np.inf)
            z = np.full((len(pts), 1), float(self.desc.lidar.mount_m[2]))
            self._scan_t.append(float(event.scan.stamp))
            self._scan_pts.append(np.hstack([pts, z]))
            if event.truth is not None:
                self._last_truth = self._segment("truth", float(event.scan.stamp), self._last_truth, event.truth)
        if snap.slam_seq != self._slam_seq and snap.slam_pose is not None:
            self._slam_seq = snap.slam_seq
            self._last_slam = self._segment("slam", snap.slam_stamp, self._last_slam, snap.slam_pose)
        if snap.map_seq != self._map_seq and snap.map is not None:
            self._map_seq = snap.map_seq
            self.rr.set_time("robot_time", duration=t)
            self._log_grid("world/map", snap.map)
        if snap.debug_seq != self._debug_seq and snap.debug:
            self._debug_seq = snap.debug_seq
            self.rr.set_time("robot_time", duration=t)
            for key in ("correlation_grid", "score_grid"):
                image = snap.debug.get(key)
                if image is not None and np.size(image) > 0:
                    self.rr.log(f"slam/{key}", self.rr.Image(_to_u8(image)))
        if snap.twin is not None and t + 1e-9 >= getattr(self, "_next_twin", -np.inf):
            self._next_twin = t + 0.5
            self._twin(t, snap.twin)
        if self._plot_t[-1] - self._plot_t[0] >= self._flush_s:
            self._flush()

    def _twin(self, t: float, twin: dict) -> None:
        """The shadow twin (2 Hz): its window's predicted and estimated paths, the residual plots, each new alarm as a log line."""
        rr = self.rr
        rr.set_time("robot_time", duration=t)
        for name, color in (("predicted", (230, 60, 200)), ("estimated", (40, 120, 230))):
            path = np.asarray(twin.get(f"{name}_path") or np.zeros((0, 2)), float).reshape(-1, 2)
            if len(path) > 1:
                rr.log(f"world/twin/{name}", rr.LineStrips3D([_lift(path, 0.03)], radii=0.008, colors=[color]))
        res = twin.get("residual")
        if res:
            rr.log("plots/twin/translation_m", rr.Scalars(float(res["translation_m"])))
            rr.log("plots/twin/heading_deg", rr.Scalars(float(np.rad2deg(res["heading_rad"]))))
        alarm = twin.get("alarm")
        if alarm is not None and alarm.get("t_s") != getattr(self, "_twin_alarm_t", None):
            self._twin_alarm_t = alarm.get("t_s")
            rr.log("twin/alarms", rr.TextLog(twin.get("alarm_line") or alarm["detail"], level="WARN"))

    def _body(self, snap: Any) -> None:
        """Body pose (sim ground truth, else the pose estimate at standing height) and the legs."""
        if snap.truth is not None:
            pos, quat = snap.truth.position, snap.truth.quat_wxyz
        else:
            x, y, yaw = snap.pose
            pos = np.array([x, y, self.desc.stance_body_height_m])
            quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        self._body_t.append(snap.t)
        self._body_pos.append(np.asarray(pos, float))
        self._body_quat.append(np.array([quat[1], quat[2], quat[3], quat[0]], float))  # xyzw
        geoms = self._sim_leg_capsules(self.robot) if self.robot is not None else None
        self._legs.append(geoms if geoms is not None else {"strips": _leg_chain(self.desc, np.asarray(snap.q))})

    def _segment(self, which: str, t: float, last: np.ndarray | None, pose: np.ndarray) -> np.ndarray:
        """Append one trajectory segment (last -> pose) at time ``t``; the viewer shows all of them (blueprint)."""
        pose = np.asarray(pose, float)
        if last is not None:
            times, strips = self._segments[which]
            times.append(t)
            strips.append(_lift(np.array([last[:2], pose[:2]])))
        return pose

    def _flush(self) -> None:
        """Send the buffered plots, body poses, legs, scans and segments as columns (far cheaper than rr.log each)."""
        rr = self.rr
        if self._plot_t:
            times = rr.TimeColumn("robot_time", duration=np.asarray(self._plot_t))
            n = len(self._plot_t)
            rr.send_columns("plots/gait_phase", indexes=[times], columns=rr.Scalars.columns(scalars=np.concatenate(self._plot_phase)).partition([8] * n))
            rr.send_columns("plots/servo_targets", indexes=[times], columns=rr.Scalars.columns(scalars=np.concatenate(self._plot_q)).partition([24] * n))
        if self._body_t:
            times = rr.TimeColumn("robot_time", duration=np.asarray(self._body_t))
            rr.send_columns("world/spider", indexes=[times],
                            columns=rr.Transform3D.columns(translation=np.array(self._body_pos), quaternion=np.array(self._body_quat)))
            if "strips" in self._legs[0]:
                strips = [strip for frame in self._legs for strip in frame["strips"]]
                rr.send_columns("world/spider/legs", indexes=[times], columns=rr.LineStrips3D.columns(strips=strips).partition([8] * len(self._legs)))
            else:
                cols = {k: np.concatenate([frame[k] for frame in self._legs]) for k in ("lengths", "radii", "translations", "quaternions")}
                sizes = [len(frame["lengths"]) for frame in self._legs]
                rr.send_columns("world/spider/legs", indexes=[times], columns=rr.Capsules3D.columns(**cols).partition(sizes))
        if self._scan_t:
            times = rr.TimeColumn("robot_time", duration=np.asarray(self._scan_t))
            sizes = [len(p) for p in self._scan_pts]
            rr.send_columns("world/spider/lidar", indexes=[times], columns=rr.Points3D.columns(positions=np.concatenate(self._scan_pts)).partition(sizes))
        for which, (seg_t, strips) in self._segments.items():
            if seg_t:
                times = rr.TimeColumn("robot_time", duration=np.asarray(seg_t))
                rr.send_columns(f"world/trajectory/{which}", indexes=[times],
                                columns=rr.LineStrips3D.columns(strips=strips).partition([1] * len(strips)))
        self._plot_t, self._plot_phase, self._plot_q = [], [], []
        self._body_t, self._body_pos, self._body_quat, self._legs = [], [], [], []
        self._scan_t, self._scan_pts = [], []
        self._segments = {"slam": ([], []), "truth": ([], [])}

    def final(self, t: float, grid: Any, slam_poses: np.ndarray, truth_poses: np.ndarray | None) -> None:
        """After the final optimisation: the map and the optimised trajectory, once; then disconnect."""
        if self._closed:
            return
        self._flush()
        rr = self.rr
        rr.set_time("robot_time", duration=t)
        if grid is not None:
            self._log_grid("world/map", grid)
        if len(slam_poses) > 1:
            rr.log("world/trajectory/slam_final", rr.LineStrips3D([_lift(slam_poses[:, :2])], radii=0.012, colors=[(230, 120, 40)]))
        self._closed = True
        rr.disconnect()

    def _log_grid(self, path: str, grid: Any, static: bool = False, opacity: float = 1.0) -> None:
        rr = self.rr
        data = np.ascontiguousarray(grid.data.astype(np.int8))
        h, w = data.shape
        rr.log(
            path,
            rr.GridMap(
                data=data.tobytes(),
                format=rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8"),
                cell_size=float(grid.resolution),
                translation=[float(grid.origin[0]), float(grid.origin[1]), 0.0 if not static else -0.001],
                colormap=rr.components.Colormap.RvizMap,
                opacity=opacity,
            ),
            static=static,
        )

    def _sim_leg_capsules(self, robot: Any) -> dict | None:
        """The sim's leg capsule geoms in the body frame, as Capsules3D fields; None off the sim."""
        model, data, ids = getattr(robot, "model", None), getattr(robot, "data", None), getattr(robot, "ids", None)
        if model is None or data is None or ids is None:
            return None
        if getattr(self, "_capsules", None) is None:
            import mujoco

            self._capsules = np.nonzero((model.geom_group == 1) & (model.geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE))[0]
        g = self._capsules
        body_pos, body_rot = data.xpos[ids.body], data.xmat[ids.body].reshape(3, 3)
        rot = np.einsum("ji,njk->nik", body_rot, data.geom_xmat[g].reshape(-1, 3, 3))  # (n, 3, 3) body frame
        half = model.geom_size[g, 1]
        centre = (data.geom_xpos[g] - body_pos) @ body_rot
        quat = Rotation.from_matrix(rot).as_quat()  # (n, 4) xyzw
        return {"lengths": 2 * half, "radii": model.geom_size[g, 0], "translations": centre - rot[:, :, 2] * half[:, None], "quaternions": quat}

    def close(self) -> None:
        """End of the stream: send what is buffered (``final`` then adds the result and disconnects)."""
        if not self._closed:
            self._flush()


def _blueprint() -> Any:
    """The layout: the world in 3-D with the trajectories accumulated over all time, plots and debug grids beside it."""
    import rerun.blueprint as rrb

    all_time = rrb.VisibleTimeRanges([rrb.VisibleTimeRange("robot_time", start=rrb.TimeRangeBoundary.infinite(),
                                                           end=rrb.TimeRangeBoundary.cursor_relative())])
    world = rrb.Spatial3DView(origin="world", name="world",
                              overrides={"world/trajectory/slam": all_time, "world/trajectory/truth": all_time})
    return rrb.Blueprint(rrb.Horizontal(
        world,
        rrb.Vertical(rrb.TimeSeriesView(origin="plots/gait_phase"), rrb.TimeSeriesView(origin="plots/servo_targets"),
                     rrb.TimeSeriesView(origin="plots/twin", name="shadow twin residual"),
                     rrb.Horizontal(rrb.Spatial2DView(origin="slam/correlation_grid"), rrb.Spatial2DView(origin="slam/score_grid"))),
        column_shares=[2, 1]))


def _spawn_viewer(rr: Any) -> None:
    """Start the Rerun viewer (the one installed beside this Python first, then PATH's)."""
    import sys

    from spider.errors import ConfigError

    beside = Path(sys.executable).parent / "rerun"
    try:
        rr.spawn(executable_path=str(beside) if beside.exists() else None)
    except RuntimeError as exc:
        raise ConfigError(f"cannot start the Rerun viewer ({str(exc).splitlines()[0]}); record with --rrd FILE and open it with `rerun FILE`") from exc


def _lift(xy: np.ndarray, z: float = 0.02) -> np.ndarray:
    xy = np.asarray(xy, float)
    return np.hstack([xy, np.full((len(xy), 1), z)])


def _to_u8(image: np.ndarray) -> np.ndarray:
    """A float image scaled to 0..255 (its own min..max), rows flipped so +y is up."""
    a = np.asarray(image, dtype=float)
    a = np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)
    lo, hi = float(a.min()), float(a.max())
    scaled = (a - lo) / (hi - lo) if hi > lo else np.zeros_like(a)
    return (scaled[::-1] * 255).astype(np.uint8)
