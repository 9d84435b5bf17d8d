"""An independent witness for real-time runs: a separate, idle process that only sleeps 1 ms
at a time and records every wake-up that came much later than asked.

It shares no code path, lock or socket with the daemon or the sim, so when it stalls at the
same moment they do, the machine (the hypervisor, another process, the kernel) took the CPU
from everyone; when they stall and it does not, the cause is in rgd. ``rgd soak`` runs one
and marks each fault as coinciding with a machine stall or not.

    python -m rgd.machine_probe OUT.json [--seconds S] [--threshold-ms 5] [--rt-priority P]
        [--cpu K]

A host can take one virtual CPU and leave the other running, so ``rgd soak`` pins one probe
to each CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from rgd.procutil import die_with_parent, set_fifo

# Well under the 10 ms that counts as a late wake-up of the 50 Hz loop, so every host stall
# long enough to make the loop late is witnessed; well above the ~0.1 ms wake-up jitter of a
# SCHED_FIFO sleeper.
THRESHOLD_MS = 5.0


def probe(seconds: float, threshold_s: float, stop=lambda: False) -> list[tuple[float, float]]:
    """[(monotonic start of the gap, gap length s)] for gaps longer than ``threshold_s``."""
    gaps: list[tuple[float, float]] = []
    prev = t0 = time.monotonic()
    while prev - t0 < seconds and not stop():
        time.sleep(0.001)
        now = time.monotonic()
        if now - prev > threshold_s:
            gaps.append((prev, now - prev))
        prev = now
    return gaps


# A fault needs the state to go stale for 3 ticks (60 ms): only a host stall of at least this
# much, seen by a probe, explains one (probes see 5-10 ms hiccups every few seconds).
FAULT_STALL_MS = 20.0


def overlapping(
    gaps: list[list[float]], t: float, before_s: float, after_s: float, min_s: float = 0.0
) -> list:
    """Gaps [start, length] of at least ``min_s`` that overlap [t - before_s, t + after_s]."""
    return [g for g in gaps
            if g[1] >= min_s and g[0] <= t + after_s and g[0] + g[1] >= t - before_s]  # fmt: skip


class MachineWitness:
    """``with MachineWitness() as w: ...`` runs one probe per CPU (SCHED_FIFO where permitted)
    for the block; afterwards ``w.result`` is the merged witness (a stall on any CPU is a
    machine stall) or None if no probe reported, and ``w.stalls_near(t, ...)`` its gaps."""

    def __init__(self, rt_priority: int | None = 50, threshold_ms: float = THRESHOLD_MS):
        self.rt_priority, self.threshold_ms = rt_priority, threshold_ms
        self.result: dict | None = None
        self._dir: Path | None = None
        self._procs: list[subprocess.Popen] = []

    def __enter__(self) -> MachineWitness:
        self._dir = Path(tempfile.mkdtemp(prefix="rgd-probe-"))
        prio = ["--rt-priority", str(self.rt_priority)] if self.rt_priority else []
        for k in sorted(os.sched_getaffinity(0)):
            args = [sys.executable, "-m", "rgd.machine_probe", str(self._dir / f"cpu{k}.json"),
                    "--threshold-ms", str(self.threshold_ms), "--cpu", str(k), *prio]  # fmt: skip
            self._procs.append(subprocess.Popen(args, preexec_fn=die_with_parent))
        return self

    def __exit__(self, *exc) -> None:
        for p in self._procs:
            p.terminate()
        for p in self._procs:
            p.wait(timeout=10)
        self.result = merge(sorted(self._dir.glob("cpu*.json")))
        shutil.rmtree(self._dir, ignore_errors=True)

    def stalls_near(
        self, t: float, before_s: float = 1.0, after_s: float = 0.2, min_ms: float = FAULT_STALL_MS
    ) -> list:
        """Witnessed stalls of at least ``min_ms`` around ``t`` (by default: ones that can
        explain a fault)."""
        if not self.result:
            return []
        return overlapping(self.result["gaps"], t, before_s, after_s, min_ms / 1e3)

    def explains_late_wakeup(self, t_wake: float, late_s: float) -> bool:
        """A loop wake-up at ``t_wake``, ``late_s`` late, is the machine's if a probe lost at
        least half that lateness in the same interval."""
        return bool(self.stalls_near(t_wake - late_s, 0.05, late_s, late_s * 1e3 / 2))

    def late_wakeups(self, t: Sequence[float], late: Sequence[float], tolerance_s: float) -> dict:
        """Wake-ups later than ``tolerance_s`` (missed deadlines) and how many of them the
        probes explain (``None`` when no probe reported)."""
        hits = [(float(a), float(b)) for a, b in zip(t, late, strict=True) if b > tolerance_s]
        n = sum(self.explains_late_wakeup(a, b) for a, b in hits) if self.result else None
        return {"late_wakeups": len(hits), "late_wakeups_with_machine_stall": n}


NOISY_STEAL_PCT = 5.0  # CPU steal above this makes a real-time run's figures a busy host's

_CPU_FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def cpu_times() -> dict[str, int] | None:
    """The machine's CPU time counters (``/proc/stat``, all CPUs), or None off Linux."""
    try:
        first = Path("/proc/stat").read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return None
    if first[0] != "cpu" or len(first) < 1 + len(_CPU_FIELDS):
        return None
    return dict(zip(_CPU_FIELDS, map(int, first[1 : 1 + len(_CPU_FIELDS)]), strict=True))


def steal_pct(before: dict[str, int] | None, after: dict[str, int] | None) -> float | None:
    """Percent of the CPU time between two ``cpu_times`` readings that the hypervisor gave to
    other guests (steal): time no process here could run, whatever its priority."""
    if not before or not after:
        return None
    total = sum(after.values()) - sum(before.values())
    return round(100.0 * (after["steal"] - before["steal"]) / total, 1) if total > 0 else None


def steal_is_noisy(steal: float | None) -> bool:
    """Whether a run's CPU steal (``steal_pct``; None: not measured) makes its real-time
    figures a busy host's, not comparable with a quiet machine's."""
    return steal is not None and steal > NOISY_STEAL_PCT


def merge(paths: list[Path]) -> dict | None:
    """One witness from the per-CPU probes' files."""
    runs = [json.loads(p.read_text()) for p in paths]
    if not runs:
        return None
    gaps = sorted(g for r in runs for g in r["gaps"])
    return {"threshold_ms": runs[0]["threshold_ms"], "gaps": gaps,
            "scheduling": f"{runs[0]['scheduling']}, one probe per CPU ({len(runs)})"}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=24 * 3600.0)
    ap.add_argument("--threshold-ms", type=float, default=THRESHOLD_MS)
    ap.add_argument("--rt-priority", type=int, default=None)
    ap.add_argument("--cpu", type=int, default=None, help="Pin the probe to this CPU.")
    a = ap.parse_args(argv)
    if a.cpu is not None:
        os.sched_setaffinity(0, {a.cpu})
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    sched = set_fifo(a.rt_priority) if a.rt_priority else "SCHED_OTHER"
    gaps = probe(a.seconds, a.threshold_ms / 1e3, stop=lambda: bool(stopping))
    rows = [[round(s, 4), round(g, 4)] for s, g in gaps]
    out = {"threshold_ms": a.threshold_ms, "scheduling": sched, "gaps": rows}
    Path(a.out).write_text(json.dumps(out))


if __name__ == "__main__":
    main()
