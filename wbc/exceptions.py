"""Exceptions raised by wbc. Every error a user can cause derives from :class:`WbcError`."""


class WbcError(Exception):
    """Base class of every wbc error."""


class ConfigError(WbcError, ValueError):
    """A configuration file or value is invalid. The message names the file and the field."""


class RobotConfigError(ConfigError):
    """A robot configuration is invalid (unknown joint, missing file, bad foot rectangle)."""


class InvalidContactError(WbcError, ValueError):
    """A contact description is physically impossible (e.g. ``x_min >= x_max``, ``mu <= 0``)."""


class BackendNotFoundError(WbcError, LookupError):
    """A controller backend or solver name is unknown or not installed."""


class OutputError(WbcError, OSError):
    """An output directory cannot be made or written (a file in its place, no permission)."""
