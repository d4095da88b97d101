"""What racer writes for people: files it creates and JSON it prints.

Files: racer never overwrites what is there (unless the command's --force says so) and never
writes through a symbolic link (the write would land where the link points, a place the user
did not name). JSON: valid JSON always, NaN and inf as null, numpy values as Python ones.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from racer.errors import RacerError


class OutputError(RacerError):
    """A file racer was asked to write cannot be written as asked."""


def new_file(path: Path, force: bool = False, command: str = "racer", has_force: bool = False) -> Path:
    """`path` checked as a file about to be written: not a link, not a folder, and not there
    unless `force` (`has_force`: the command has a --force to suggest). Its folder is created."""
    path = Path(path)
    try:
        return _check_new(path, force, command, has_force)
    except OSError as exc:  # a name too long for the file system, a parent that is a file
        raise OutputError(f"{str(path)[:160]}: cannot be written here ({exc.strerror or exc.__class__.__name__})") from None


def _check_new(path: Path, force: bool, command: str, has_force: bool) -> Path:
    if path.is_symlink():
        raise OutputError(f"{path}: is a symbolic link; {command} writes only to the path named (give the link's target instead)")
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; expected a file path")
    if path.exists() and not force:
        how = "choose another path or add --force" if has_force else f"choose another path ({command} never overwrites)"
        raise OutputError(f"{path}: a file is already there; {how}")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def clean(x):  # noqa: ANN001, ANN201
    """A record with NaN and inf as null (valid JSON), numpy values as Python ones."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return clean(x.item())
    if isinstance(x, Path):
        return str(x)
    return x


def json_text(record: object, indent: int | None = None) -> str:
    """Strict JSON of a record: NaN and inf become null, never a bare NaN."""
    return json.dumps(clean(record), allow_nan=False, indent=indent)
