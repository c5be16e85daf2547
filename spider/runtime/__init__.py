"""The one control loop and what feeds it; it knows no estimator, navigator or viewer by name.

- ``loop``: ``ControlLoop``, the seven-line loop of docs/design.md, and its protocols.
- ``pacing``: sim as fast as it can, sim held to the wall clock, wall clock on the robot.
- ``scan_feed``: odometry history, the motion prior of each scan in the world frame.
- ``stream``: the typed ``Snapshot`` and the state stream observers subscribe to.
- ``command_source``, ``command_file``, ``keyboard``: command sources and the stack (person wins).
- ``vocabulary``: the command vocabulary (gait commands and the loop's own commands).
- ``truth``: sim ground truth for the snapshots, read in one explicit place.
- ``drive``: the bare gait-to-robot drive without an estimator (walking tests).
"""
