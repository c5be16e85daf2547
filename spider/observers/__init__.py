"""Everything that only watches the state stream; none of them can delay a tick.

- ``progress``: the terminal progress bar and the run's summary lines.
- ``viz``, ``nav_viz``, ``localization_viz``: the Rerun viewer and its navigation / localisation parts.
- ``recorder``, ``mcap_recorder``, ``ros2_schemas``: msgpack and MCAP recordings (ROS 2 messages).
- ``nav_evaluation``: sim-only navigation measures (collisions, clearance, coverage) from the truth.
"""
