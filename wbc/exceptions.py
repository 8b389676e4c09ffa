"""Exceptions raised by wbc. Every error a user can cause derives from :class:`WbcError`."""

import reprlib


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


_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxstring, _BRIEF.maxother, _BRIEF.maxlong = 3, 60, 60, 40
_BRIEF.maxdict = _BRIEF.maxlist = _BRIEF.maxtuple = _BRIEF.maxset = 6

BRIEF_LENGTH = 120
"""Longest value an error message shows, characters."""


def brief(value: object) -> str:
    """``repr(value)`` cut short for an error message: at most :data:`BRIEF_LENGTH`
    characters, 3 levels of nesting and 6 items per container, however large the value (a
    YAML alias bomb expands to billions of items)."""
    text = _BRIEF.repr(value)
    return text if len(text) <= BRIEF_LENGTH else text[: BRIEF_LENGTH - 3] + "..."


def shorten(text: str, limit: int = 400) -> str:
    """``text`` (an error message of another library, say) cut to ``limit`` characters."""
    return text if len(text) <= limit else text[: limit - 3] + "..."
