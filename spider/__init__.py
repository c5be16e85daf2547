"""Spider twin: the robot side of the stack, in folders that name its layers.

- ``robot/``: the robot contract (hal) and what every backend shares: description, servo layer,
  lidar mode, fall rule, the servo power-down on exit.
- ``runtime/``: the one control loop, its pacing, the scan feed, the state stream, the command
  sources and their vocabulary, sim truth for the snapshots.
- ``estimators/``: the SLAM and localisation runners behind the loop's pose-estimator slot.
- ``navigation/``: the navigator (goals and exploration as a command source).
- ``observers/``: what only watches the stream: progress, Rerun, recorders, sim measures.
- ``session/``: the composition root that assembles a run from options.
- ``station/``: the web panel. ``link/``: the signed UDP link. ``cli/``: thin commands.

``errors`` and ``paths`` are shared by all of them.
"""

__version__ = "0.1.0"
