"""The robot contract and what every backend shares.

- ``hal``: the ``Robot`` protocol and ``LidarScan`` (DESIGN.md's contract), optional capabilities.
- ``description``: the robot description YAML (geometry, servo map, gait, faults), validated.
- ``servo``: joint angle -> servo angle -> pulse -> PCA9685 ticks, clamping and NaN rejection.
- ``lidar_mode``: the lidar's rate and sector, checked against what the backend can do.
- ``fall``: when a body counts as fallen.
- ``lifecycle``: stop signals (SIGINT, SIGTERM, SIGHUP) handled as Ctrl-C, the outputs still written;
  servos powered down on every way out (end, error, signal).
"""
