"""racer's exceptions. Every one derives from RacerError, which the compiled module defines so
that errors raised in Rust and in Python share one base."""

from __future__ import annotations

from racer._native import EstimationError, GeometryError, ParameterError, RacerError

MAX_MESSAGE_CHARS = 400  # an error is one line a person reads, whatever the input was

__all__ = ["RacerError", "ParameterError", "GeometryError", "EstimationError", "ConfigError", "LogError"]


class ConfigError(RacerError):
    """A file a person edits (track, vehicle, tuning) is unreadable or invalid.

    The message is one line: the file, the field and what was expected.
    """

    def __init__(self, path: str, field: str, expected: str) -> None:
        self.path = path
        self.field = field
        self.expected = expected
        where = f"{path}: {field}" if field else path
        line = f"{where}: {expected}".replace("\n", " ")
        super().__init__(line if len(line) <= MAX_MESSAGE_CHARS else line[: MAX_MESSAGE_CHARS - 3] + "...")


class LogError(RacerError):
    """A flight log cannot be written or read."""
