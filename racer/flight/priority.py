"""Thread priorities for the real-time flight, where the OS allows them (Linux; SCHED_FIFO
needs root or CAP_SYS_NICE). On a loaded 2-core machine the control thread's 50 Hz deadline
and the sensors' stream must win the CPU over GateNet's and the log's bulk work; a refused
request leaves the thread as it was and says so in the thread figures."""

from __future__ import annotations

import os
import threading


def set_thread_priority(kind: str) -> str:
    """`kind`: 'deadline' (SCHED_FIFO, for control and the simulated world's clock), 'normal',
    or 'background' (nice 10, for the log's encoding). Returns what was set."""
    try:
        if kind == "deadline":
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))  # 0: the calling thread on Linux
            return "fifo"
        if kind == "background":
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)
            return "nice10"
    except (AttributeError, OSError, PermissionError):
        return "unchanged"
    return "normal"
