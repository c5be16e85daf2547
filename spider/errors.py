"""The project's one exception base class and its few specialisations."""


class SpiderError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(SpiderError):
    """A description, world, command file or option is invalid; the message names the fix."""


class JointTargetError(SpiderError, ValueError):
    """Joint targets are malformed (wrong shape, NaN, inf): nothing was sent to the servos."""


class BackendError(SpiderError):
    """A backend cannot start or lost its robot (missing hardware, link down)."""
