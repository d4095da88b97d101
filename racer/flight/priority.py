"""Thread priorities for the real-time flight, where the OS allows them (Linux). The log's
encoding threads and the simulator's renderer yield the CPU (nice 10) to the flight's threads.
SCHED_FIFO for the control thread was tried and dropped: a FIFO thread waiting for the GIL
starves the thread that holds it (vision fell from ~50 to ~25 Hz on 2 cores)."""

from __future__ import annotations

import os
import threading


def set_thread_priority(kind: str) -> str:
    """`kind` 'background' (nice 10) or 'normal'. Returns what was set ('unchanged' where
    the OS refused)."""
    if kind != "background":
        return "normal"
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)
    except (AttributeError, OSError):
        return "unchanged"
    return "nice10"
