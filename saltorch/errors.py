"""Errors raised for a user's mistake (bad config, bad clip, bad argument).

The CLI turns a :class:`SaltorchError` into one line on stderr and a non-zero exit; anything else is a bug
and keeps its traceback.
"""

__all__ = [
    "ClipError",
    "ConfigError",
    "SaltorchError",
]


class SaltorchError(Exception):
    """Base of every error that a user's input (not a bug) can cause."""


class ConfigError(SaltorchError, ValueError):
    """A config key, type or value that is not allowed; the message names the key."""


class ClipError(SaltorchError, ValueError):
    """A clip that cannot be read: missing file, undecodable video, malformed ground truth."""
