"""Thread priorities for the real-time flight, where the OS allows them.

Work that must not delay the flight's threads runs at the OS's idle priority (Linux
SCHED_IDLE, which any user may set for a thread of their own; nice 10 elsewhere): the
simulator's renderer, the log's encoding threads and GateNet's compute
(racer/vision/runtime.py's yield_cpu). A flight thread that wakes then takes a core from them
at once, instead of after the running thread's time slice, and a thread holding the GIL is
not left waiting behind them. On 2 cores this took the control thread's p99 period jitter
from about 4.7 ms to about 1.5 ms with every frame still logged (benches/bench_realtime.py).

The control thread itself asks for a real-time policy (SCHED_RR, `raise_thread_priority`)
where the OS grants one (root, CAP_SYS_NICE or an RLIMIT_RTPRIO, as on a flight computer):
the other flight threads at normal priority still kept its wake-up 1-4 ms late at p99, the
GIL free, in the machine's slow phases. Where it is refused the thread stays as it is and the
summary says so. (A FIFO control thread tried before GateNet had a thread of its own halved
the vision rate; with this layout vision keeps its 60 Hz, benches/bench_realtime.py.)
"""

from __future__ import annotations

import os
import threading

CONTROL_RT_PRIORITY = 10  # ours: SCHED_RR 1-99; low, as nothing else in the program is real-time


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


def raise_thread_priority(rt_priority: int = CONTROL_RT_PRIORITY) -> str:
    """The calling thread to SCHED_RR at `rt_priority` (Linux; needs root, CAP_SYS_NICE or an
    RLIMIT_RTPRIO at least that high); returns 'rr<N>', or 'unchanged' where the OS refused.
    Only for a thread that sleeps most of each period: a real-time thread that spins keeps a
    core from every normal thread (the kernel's RT throttling leaves them 5 %)."""
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(rt_priority))
        return f"rr{rt_priority}"
    except (AttributeError, OSError):
        return "unchanged"
