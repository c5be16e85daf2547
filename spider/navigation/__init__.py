"""The navigator: goals and exploration turned into walk commands (a command source of the stack).

- ``navigator``: ``Navigator`` (costmap, planner, follower, exploration from ``nav/``) and ``NavTask``.
"""
