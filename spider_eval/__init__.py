"""Evaluation in the sim with ground truth; used by tests, scripts and `spider eval`, never by the product.

- ``harness``: `spider run`'s own loop configured for evaluation (in step, sim truth, scheduled actions).
- ``nav_scenarios``, ``nav_figure``: navigation scenarios in built-in and generated worlds, figures.
- ``loc_harness``: localisation runs on the harness.
- ``stress``, ``carmen_stress``, ``walk_cache``: SLAM stress suites in generated buildings.
- ``trace``: the gait trace of the walking tests and the gait benchmark.
- ``station_harness``: the station's browser-test harness.
- ``slot``: the estimator-slot defaults of evaluation estimators that make no map.
"""
