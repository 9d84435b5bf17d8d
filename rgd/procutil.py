"""Process hygiene: children of the daemon must not outlive it, real-time priority where
permitted, and no inherited priority for children that must not have it."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux only), so a
    SIGKILLed daemon leaves no sim or generator worker behind."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)


def set_fifo(priority: int) -> str:
    """SCHED_FIFO at ``priority`` for the calling thread (threads it starts inherit it);
    returns what happened, for the start-up log."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO {priority}"
    except (OSError, AttributeError) as e:
        return f"SCHED_FIFO not permitted ({e})"


def set_normal_scheduling() -> None:
    """Back to SCHED_OTHER: a child of a real-time loop (the generator worker) must not
    inherit its priority, or its seconds-long inference would starve the loop."""
    with contextlib.suppress(OSError, AttributeError):
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def set_idle_scheduling() -> str:
    """SCHED_IDLE for the calling process: any normal or real-time task that wakes preempts
    it at once, so a worker at this class cannot delay the control loop by a time slice."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return "SCHED_IDLE"
    except (OSError, AttributeError) as e:
        return f"SCHED_IDLE not available ({e})"
