"""Reading what a user gives: the one rule for files that only look like files.

A pipe, a socket or a device passed where racer expects a file would block a read for ever
(or stream without end), so every reader asks `imread` or `special` first.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def special(path: Path | str) -> bool:
    """True for something that exists and is neither a regular file nor a folder."""
    p = Path(path)
    return p.exists() and not p.is_file() and not p.is_dir()


def imread(path: Path | str, flags: int = cv2.IMREAD_COLOR) -> np.ndarray | None:
    """cv2.imread of a regular file; None for anything else (as cv2 answers an unreadable one)."""
    return cv2.imread(str(path), flags) if Path(path).is_file() else None
