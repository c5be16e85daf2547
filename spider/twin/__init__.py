"""The shadow twin: a nominal model fed the robot's joint targets, compared with the estimated motion."""
