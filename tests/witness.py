"""Judging real-time outcomes: against ``rgd.machine_probe``'s independent witness (a fault or a
missed deadline where none is expected passes only when the probes saw the machine stall too),
and against how late the reacting loop itself ran (``lateness``)."""

from __future__ import annotations

import math
import re
import time

import lcm_types as T
from rgd.machine_probe import MachineWitness

# faults the safety layer raises when the host takes the CPU from the loop or the sim
STALL_FAULTS = ("stale state", "watchdog", "robot motors in damping")


def lost_in_any_window(gaps: list, t0: float, t1: float, length: float) -> float:
    """The most time [s] the probes lost (union of their gaps, any CPU) within any stretch of
    ``length`` s in [t0, t1]: a host that steals the CPU in many short slices (dense steal)
    stalls a loop for as long as one long freeze does, with no single long gap."""
    spans = sorted((max(g[0], t0), min(g[0] + g[1], t1)) for g in gaps if g[0] + g[1] > t0)
    merged: list[list[float]] = []
    for a, b in (sp for sp in spans if sp[0] < sp[1]):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    best = 0.0
    for start, _ in merged:  # a best window starts where some lost span starts
        end = start + length
        best = max(best, sum(max(0.0, min(b, end) - max(a, start)) for a, b in merged))
    return best


def assert_machine_stall_explains(s, machine: MachineWitness, t0: float, t1: float) -> None:
    """Status ``s`` (a fault in [t0, t1]) is the answer to a host freeze the probes saw: one
    stall long enough to cause it, or, for a fault that names how long the loop or the state
    was stalled ("... 147 ms"), probes that lost at least half that time within it."""
    assert s.fault_reason.startswith(STALL_FAULTS), s.fault_reason
    gaps = machine.result["gaps"] if machine.result else []
    if machine.stalls_near(t1, before_s=t1 - t0, after_s=0.0):
        return
    named = re.search(r"(\d+(?:\.\d+)?) ms", s.fault_reason)
    stall = float(named.group(1)) / 1e3 if named else None
    lost = lost_in_any_window(gaps, t0 - stall, t1, stall) if stall else 0.0
    assert stall and lost >= stall / 2, (
        f"{s.fault_reason}, with no machine stall (probes lost {lost * 1e3:.0f} ms of it); "
        f"probes in the window: {[g for g in gaps if t0 <= g[0] <= t1]}"
    )


def only_machine_stalls(
    machine: MachineWitness, startup: list, s=None, t0: float = 0.0, t1: float = 0.0
) -> None:
    """The faults ``reach_idle`` reset on the way to IDLE, and ``s`` (a fault in [t0, t1] where
    none is expected, or None), pass only as the safety layer's answers to host freezes that
    the independent probes saw too."""
    for a, b, f in startup:
        assert_machine_stall_explains(f, machine, a, b)
    if s is not None:
        assert_machine_stall_explains(s, machine, t0, t1)


def misses_explained(machine: MachineWitness, t0: float, t1: float, period: float) -> int:
    """Deadline misses of a ``period`` loop that the stalls witnessed in [t0, t1] account for
    (a stall of length g can cost ceil(g / period) + 1 deadlines)."""
    stalls = machine.stalls_near(t1, before_s=t1 - t0, after_s=0.0, min_ms=period * 1e3 / 2)
    return sum(math.ceil(g / period) + 1 for _, g in stalls)


def steal_share(steal_pct: float, ticks: int) -> int:
    """The deadlines a loop of ``ticks`` ticks can lose to the hypervisor's steal: its share
    of them, rounded up. Steal comes in slices shorter than the probes can see (a 7 ms one on
    top of a tick's own work is a wake-up over half a period late), so any steal at all can
    cost a deadline, and more steal costs more."""
    return math.ceil(max(0.0, steal_pct) / 100.0 * ticks)


def lateness(stamps: list[float], period: float, t0: float, t1: float) -> float:
    """How late a periodic sender ran in [t0, t1] [s]: the sum of each gap between its
    consecutive messages beyond one period, from the sender's own stamps. A reaction that
    takes N periods on an on-time loop takes at most that much longer on a loaded host."""
    ts = sorted(t for t in stamps if t0 - period <= t <= t1)
    return float(sum(max(0.0, b - a - period) for a, b in zip(ts[:-1], ts[1:], strict=True)))


def reach_idle(daemon, machine: MachineWitness | None, faults: list, timeout: float = 120) -> None:
    """Wait for ``daemon`` (a ``DaemonProcess``) to reach IDLE. Under a witness, a fault on the
    way there (a host freeze can age the state past its limit) is reset once and appended to
    ``faults`` as (t0, t1, status), to be checked against the probes afterwards with
    ``assert_machine_stall_explains``; without a witness it fails the start."""
    t0 = time.monotonic()
    try:
        daemon.wait_state("IDLE", timeout=timeout)
        return
    except TimeoutError:
        s = daemon.client.statuses[-1]
        if machine is None or s.state != T.status_t.DAMP:
            raise
    faults.append((t0, time.monotonic(), s))
    daemon.client.control(T.control_t.RESET, lambda s: s.state != T.status_t.DAMP)
    daemon.wait_state("IDLE", timeout=30)
