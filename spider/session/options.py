"""What one run is made of, as plain values, and where it starts: options, defaults, the backend opener.

``RunOptions`` holds every flag of `spider run` and `spider teleop` as a value; the station and the
benchmarks fill one in directly. ``open_backend`` turns the options into a robot and the start
pose of odometry and SLAM (the world's spawn in the sim, the origin on the robot).
"""

from __future__ import annotations

import datetime as _dt
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_WORLD = "room"
DEFAULT_ROUTES = {"room": "room_loop", "office": "office_loop", "loop": "loop_corridor"}  # built-in world -> its built-in route


def default_route(world: str) -> str:
    """The built-in route written for a built-in world; ConfigError when there is none."""
    from spider.runtime.command_source import builtin_routes
    from spider.errors import ConfigError

    if world in DEFAULT_ROUTES:
        return DEFAULT_ROUTES[world]
    raise ConfigError(f"no built-in route for world '{world}': give --commands FILE or --route NAME "
                      f"(built-in routes: {', '.join(builtin_routes())})")


@dataclass
class RunOptions:
    """Everything `spider run` and `spider teleop` take (CLI flags as plain values)."""

    backend: str = "sim"
    world: str | None = None
    commands: Path | None = None
    route: str | None = None
    duration_s: float | None = None
    seed: int = 0
    out: Path | None = None
    rrd: Path | None = None
    viz: bool = False
    realtime: bool = False
    record: Path | None = None
    progress: bool = True
    key: str | None = None  # link key file (udp backend)
    description: Path | None = None  # robot description YAML (sim, real); None: models/spider.yaml
    lidar_port: str | None = None  # real only; None: the backend's default (/dev/ttyUSB0)
    no_lidar: bool = False  # real only: run without the lidar
    shadow: bool | None = None  # the shadow twin beside the loop; None: on for real and udp://, off for sim
    shadow_description: Path | None = None  # the shadow's NOMINAL description; None: models/spider.yaml, faults dropped
    adapt: bool = False  # take the shadow twin's offers on its own ("walk without L3": LegLost); needs the shadow


def shadow_on(opts: "RunOptions") -> bool:
    """--shadow / --no-shadow, else the default: on for the robot (real, udp://), off in the sim."""
    return opts.shadow if opts.shadow is not None else opts.backend != "sim"


def default_out_dir(base: Path | None = None) -> Path:
    """./runs/<UTC timestamp>/ under the current folder (unique)."""
    root = (base or Path.cwd()) / "runs"
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
    out, n = root / stamp, 1
    while out.exists():
        n += 1
        out = root / f"{stamp}-{n}"
    return out


def open_backend(opts: RunOptions, world: Any) -> tuple[Any, Any]:
    """The robot and the SLAM start pose: the world's spawn in the sim, the origin on the robot."""
    import numpy as np

    from spider.session.backends import open_robot
    from spider.robot.description import load_description
    from spider.errors import ConfigError

    options = {"description": load_description(opts.description)} if opts.description is not None else {}
    if opts.backend != "real" and (opts.lidar_port is not None or opts.no_lidar):
        raise ConfigError("--lidar-port and --no-lidar apply to --backend real only")
    if opts.backend == "sim":
        return open_robot("sim", world=world, seed=opts.seed, **options), np.asarray(world.spawn, dtype=float)
    if opts.backend.startswith("udp://"):
        if options:
            raise ConfigError("--description applies to sim and real; over udp:// the robot's own description is used")
        robot = open_robot(opts.backend, key_file=opts.key)
        from spider.link.keys import fingerprint  # `spider serve` prints the same: the check that both ends are paired

        print(f"spider: linked to the robot at {opts.backend} (key {fingerprint(robot.key)})", file=sys.stderr, flush=True)
        return robot, np.zeros(3)
    if opts.no_lidar:
        options["lidar_port"] = None
    elif opts.lidar_port is not None:
        options["lidar_port"] = opts.lidar_port
    return open_robot(opts.backend, **options), np.zeros(3)
