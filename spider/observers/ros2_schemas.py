"""ROS 2 message definitions (.msg text) for the MCAP recorder, so no ROS install is needed.

MCAP's ``ros2msg`` schema encoding stores a type's .msg text followed by every type it uses, each
after a line of 80 ``=`` and ``MSG: pkg/Type`` (the layout rosbag2 writes). The standard types
below are copied from ROS 2 (common_interfaces, rcl_interfaces; comments dropped); readers (Foxglove,
rosbag2, mcap_ros2) decode from this text. ``spider_msgs/msg/ScanEvent`` is ours: one lidar
revolution exactly as the loop handed it to SLAM (float64 per-sample angles, ranges and time
offsets, the odometry and its covariance at the scan's stamp), so ``spider slam run.mcap`` replays
bit for bit what a standard LaserScan (float32, evenly spaced) can only approximate.
"""

from __future__ import annotations

_SEP = "=" * 80

_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "Vector3  linear\nVector3  angular\n",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"),
    "sensor_msgs/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    "nav_msgs/Odometry": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    "nav_msgs/MapMetaData": (
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n"
        "geometry_msgs/Pose origin\n"),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    "spider_msgs/ScanEvent": (
        "# One lidar revolution as the spider's control loop fed it to SLAM (spider twin).\n"
        "std_msgs/Header header          # stamp: first sample (nanoseconds), frame_id: laser\n"
        "float64 stamp                   # robot time of the first sample [s], exact\n"
        "float64[] angles                # [rad] CCW, ascending, per sample (not evenly spaced)\n"
        "float64[] ranges                # [m], NaN = no return\n"
        "float64[] offsets               # [s] since stamp, per sample\n"
        "uint8[] quality                 # 0..63, RPLidar style\n"
        "float64[3] odom                 # gait odometry at stamp, odom frame: x [m], y [m], yaw [rad]\n"
        "float64[9] odom_cov             # covariance of the motion since the previous scan, row major\n"
        "bool has_truth                  # sim: truth holds the ground-truth pose at stamp\n"
        "float64[3] truth                # map frame: x [m], y [m], yaw [rad]\n"),
    "spider_msgs/TwinStatus": (
        "# The shadow twin's view (spider/twin/shadow.py): predicted vs estimated motion over its window, alarm, diagnosis.\n"
        "std_msgs/Header header          # stamp: the tick's robot time\n"
        "bool has_residual               # false until the first full window\n"
        "float64 span_s                  # window the motions are compared over [s]\n"
        "float64 translation_m           # end-point distance of predicted and estimated motion [m]\n"
        "float64 heading_rad             # estimated minus predicted turn [rad], CCW positive\n"
        "float64 along_m                 # along the predicted travel [m]; negative: fell short\n"
        "float64 lateral_m               # sideways [m]\n"
        "float64 translation_per_m       # per metre the prediction walked\n"
        "float64 heading_per_s           # [rad/s]\n"
        "float64 pred_m                  # the prediction's path length in the window [m]\n"
        "bool alarm                      # an alarm is in force\n"
        "string alarm_kind               # damage, slip or collision; empty when none\n"
        "float64 alarm_t_s               # robot time it was raised [s]\n"
        "string alarm_detail\n"
        "string diagnosis_state          # empty, running, unavailable, failed or done\n"
        "string[] diagnosis              # ranked fault hypotheses, best first (\"L3.femur limp\")\n"
        "float64[] diagnosis_p           # their probabilities\n"
        "string offer                    # what the diagnosis offers (\"walk without L3\"), empty when nothing\n"
        "string offer_leg                # the leg it would fold (\"L3\"), empty when none\n"
        "float64 offer_p                 # that leg's summed probability\n"
        "bool offer_taken                # --adapt took it (the loop issued LegLost)\n"),
}

# what each type uses (direct and indirect), in the order the definitions are appended
_USES = {
    "std_msgs/Header": ["builtin_interfaces/Time"],
    "geometry_msgs/Pose": ["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    "geometry_msgs/PoseStamped": ["std_msgs/Header", "geometry_msgs/Pose"],
    "geometry_msgs/PoseWithCovariance": ["geometry_msgs/Pose"],
    "geometry_msgs/Twist": ["geometry_msgs/Vector3"],
    "geometry_msgs/TwistWithCovariance": ["geometry_msgs/Twist"],
    "geometry_msgs/Transform": ["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    "geometry_msgs/TransformStamped": ["std_msgs/Header", "geometry_msgs/Transform"],
    "tf2_msgs/TFMessage": ["geometry_msgs/TransformStamped"],
    "sensor_msgs/LaserScan": ["std_msgs/Header"],
    "sensor_msgs/JointState": ["std_msgs/Header"],
    "nav_msgs/Odometry": ["std_msgs/Header", "geometry_msgs/PoseWithCovariance", "geometry_msgs/TwistWithCovariance"],
    "nav_msgs/MapMetaData": ["builtin_interfaces/Time", "geometry_msgs/Pose"],
    "nav_msgs/OccupancyGrid": ["std_msgs/Header", "nav_msgs/MapMetaData"],
    "spider_msgs/ScanEvent": ["std_msgs/Header"],
    "spider_msgs/TwinStatus": ["std_msgs/Header"],
}


def _closure(name: str) -> list[str]:
    out: list[str] = []
    for dep in _USES.get(name, []):
        for d in [dep, *_closure(dep)]:
            if d not in out:
                out.append(d)
    return out


def schema_name(name: str) -> str:
    """'sensor_msgs/LaserScan' -> 'sensor_msgs/msg/LaserScan' (the schema name rosbag2 writes)."""
    pkg, typ = name.split("/")
    return f"{pkg}/msg/{typ}"


def msgdef(name: str) -> str:
    """The full ros2msg schema text of ``name`` ('pkg/Type'), dependencies appended."""
    if name not in _DEFS:
        raise KeyError(f"no message definition for {name!r}; known: {', '.join(sorted(_DEFS))}")
    parts = [_DEFS[name]] + [f"{_SEP}\nMSG: {d}\n{_DEFS[d]}" for d in _closure(name)]
    return "".join(parts)


def own_definition(name: str) -> str:
    """The .msg text of ``name`` alone (no dependencies), e.g. to register it with a CDR library."""
    return _DEFS[name]


TYPES = tuple(sorted(_DEFS))
