"""The composition root: assembles one run from its options and writes what it leaves behind.

- ``options``: ``RunOptions`` (the flags of `spider run` as values), defaults, the backend opener.
- ``backends``: backends by name (sim, real, udp://HOST:PORT), imported lazily.
- ``session``: ``build`` -> ``Session.run`` -> ``collect`` -> ``write``.
- ``nav_setup``: the navigator, its task and observers from the navigation flags.
- ``outputs``, ``metrics``, ``trajectory_figure``: the files of DESIGN.md, metrics.json, trajectory.png.
- ``realtime``: the process measures for a loop held to the wall clock.
- ``memory``: glibc's mmap threshold fixed for long SLAM processes (`spider slam`, `spider localize`).
- ``sweep_report``: what a gait sweep leaves behind.
"""
