"""The independent stall witness: a process frozen for a while reports that gap."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

from rgd.machine_probe import THRESHOLD_MS, MachineWitness, overlapping, probe
from tests.conftest import REPO


def test_overlapping_window():
    gaps = [[10.0, 0.05], [20.0, 0.1]]
    assert overlapping(gaps, 10.5, before_s=1.0, after_s=0.2) == [[10.0, 0.05]]
    assert overlapping(gaps, 19.9, before_s=1.0, after_s=0.2) == [[20.0, 0.1]]
    assert overlapping(gaps, 15.0, before_s=1.0, after_s=0.2) == []
    assert overlapping(gaps, 10.5, before_s=1.0, after_s=0.2, min_s=0.06) == []  # too short


def test_quiet_run_returns_quickly():
    t0 = time.monotonic()
    gaps = probe(0.2, threshold_s=0.5)
    assert time.monotonic() - t0 < 2.0 and gaps == []


def test_frozen_probe_records_the_gap(tmp_path):
    out = tmp_path / "p.json"
    p = subprocess.Popen([sys.executable, "-m", "rgd.machine_probe", str(out)], cwd=REPO)
    time.sleep(1.0)  # imported and probing
    p.send_signal(signal.SIGSTOP)
    time.sleep(0.3)
    p.send_signal(signal.SIGCONT)
    time.sleep(0.2)
    p.terminate()
    assert p.wait(timeout=10) == 0
    w = json.loads(out.read_text())
    assert w["threshold_ms"] == THRESHOLD_MS
    assert any(g >= 0.25 for _, g in w["gaps"]), w["gaps"]


def test_witness_merges_one_probe_per_cpu():
    with MachineWitness(rt_priority=None) as w:
        time.sleep(1.0)
        frozen = w._procs[0]
        frozen.send_signal(signal.SIGSTOP)
        t = time.monotonic()
        time.sleep(0.3)
        frozen.send_signal(signal.SIGCONT)
        time.sleep(0.2)
    assert f"one probe per CPU ({len(w._procs)})" in w.result["scheduling"]
    assert [g for g in w.stalls_near(t, before_s=0.1, after_s=0.5) if g[1] >= 0.25]
    assert not w.stalls_near(t - 5.0, before_s=0.1, after_s=0.1)


def test_steal_pct_is_the_stolen_share_of_all_cpu_time():
    from rgd.machine_probe import cpu_times, steal_pct

    a = dict.fromkeys(("user", "nice", "system", "idle", "iowait", "irq", "softirq"), 0)
    b = {**a, "user": 60, "idle": 20}
    assert steal_pct({**a, "steal": 0}, {**b, "steal": 20}) == 20.0
    assert steal_pct({**a, "steal": 5}, {**a, "steal": 5}) is None  # no time passed
    assert steal_pct(None, {**b, "steal": 1}) is None
    now = cpu_times()
    assert now is None or set(now) >= {"user", "idle", "steal"}


def test_noisy_steal_is_over_the_limit_and_unmeasured_is_not():
    from rgd.machine_probe import NOISY_STEAL_PCT, steal_is_noisy

    assert steal_is_noisy(NOISY_STEAL_PCT + 0.1)
    assert not steal_is_noisy(NOISY_STEAL_PCT) and not steal_is_noisy(0.0)
    assert not steal_is_noisy(None)  # off Linux: no verdict rather than a false alarm
