"""What fills the loop's pose-estimator slot.

- ``slam_runner``: SLAM in step or beside the loop.
- ``localization_runner``: Monte Carlo localisation on a saved map, in step or beside the loop.
- ``worker``: the shared bounded-queue worker thread both runners use when paced.
"""
