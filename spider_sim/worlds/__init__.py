"""The twin's worlds: ROS map_server floor plans turned into MuJoCo walls, and generated buildings.

- ``world``: load a world (built-in name or map YAML), its walls and movable boxes.
- ``floorplan``: the office floor plan and generated worlds for navigation.
- ``buildings``, ``carmen_plans``: generated buildings for the SLAM stress suites.
"""
