"""Spider twin: the robot contract, description, servo layer, link, control loop and CLI."""

__version__ = "0.1.0"
