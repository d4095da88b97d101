"""Thread priorities for the real-time flight, where the OS allows them.

Work that must not delay the flight's threads runs at the OS's idle priority (Linux
SCHED_IDLE, which any user may set for a thread of their own; nice 10 elsewhere): the
simulator's renderer, the log's encoding threads and GateNet's compute
(racer/vision/runtime.py's yield_cpu). A flight thread that wakes then takes a core from them
at once, instead of after the running thread's time slice, and a thread holding the GIL is
not left waiting behind them. On 2 cores this took the control thread's p99 period jitter
from about 4.7 ms to about 1.5 ms with every frame still logged (benches/bench_realtime.py). SCHED_FIFO for the control thread was tried and dropped: a FIFO thread waiting
for the GIL starves the thread that holds it (vision fell from ~50 to ~25 Hz on 2 cores).
"""

from __future__ import annotations

import os
import threading


def lower_thread_priority(idle: bool = True) -> str:
    """The calling thread to SCHED_IDLE (`idle`; lockstep, which has no deadlines, asks for
    nice 10 only), else nice 10; returns which ('idle', 'nice10', or 'unchanged' where the OS
    refused). A thread cannot raise itself back unprivileged: call it in a thread that stays
    in the background."""
    if idle:
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))  # 0: the calling thread, on Linux
            return "idle"
        except (AttributeError, OSError):
            pass
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)
        return "nice10"
    except (AttributeError, OSError):
        return "unchanged"
