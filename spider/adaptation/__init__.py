"""Adaptation to damage: a gait repertoire (MAP-Elites) and Intelligent Trial and Error on the robot (Cully et al. 2015).

Pure libraries over numpy (map_elites, gp, ite, free_heading: where a trial may walk on a live map) plus spider.robot and spider.runtime; what runs
trials (the twin's evaluations on Ray, a trial through the run loop) is the session's.
"""
