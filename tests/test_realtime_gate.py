"""The real-time gate (tests/realtime_gate.py): a real-time test's failure is not judged only
while the host's CPU steal is over the limit (``steal_is_noisy``); other tests and a quiet
host fail as usual."""

from __future__ import annotations

import pytest

import tests.realtime_gate as gate

pytest_plugins = ["pytester"]

INNER = """
import pytest

@pytest.mark.realtime
def test_late_loop():
    assert 88 <= 85

@pytest.mark.realtime
def test_on_time_loop():
    assert 40 <= 85

def test_not_real_time():
    assert 88 <= 85
"""


def _host_with_steal(monkeypatch, pct: int) -> None:
    """/proc/stat counters of a host where the hypervisor takes ``pct`` % of the CPU time."""
    calls = iter(range(1, 10_000))

    def fake():
        n = next(calls)
        return {"user": n * (100 - pct), "nice": 0, "system": 0, "idle": 0, "iowait": 0,
                "irq": 0, "softirq": 0, "steal": n * pct}  # fmt: skip

    monkeypatch.setattr(gate, "cpu_times", fake)
    monkeypatch.setattr(gate, "_SEEN", [])  # the outer session's table stays its own


def _run(pytester):
    pytester.makeini("[pytest]\nmarkers =\n    realtime: judged against the wall clock\n")
    pytester.makepyfile(test_inner=INNER)
    return pytester.runpytest_inprocess("-p", "tests.realtime_gate", "-p", "no:cacheprovider")


def test_a_failure_at_high_steal_is_reported_as_not_judged(pytester, monkeypatch):
    _host_with_steal(monkeypatch, 40)
    res = _run(pytester)
    res.assert_outcomes(passed=1, failed=1, xfailed=1)  # the unmarked test still fails
    res.stdout.fnmatch_lines(
        ["*1 of 2 judged; steal during them 40-40 %, 2 above the 5 % limit*",
         "NOT JUDGED (40 % steal): test_inner.py::test_late_loop",
         "*assert 88 <= 85*"]
    )  # fmt: skip


@pytest.mark.parametrize("pct", [0, 4, 5])
def test_below_the_limit_a_failure_is_a_failure(pytester, monkeypatch, pct):
    """Up to the limit itself: the gate and rgd's reports call the same hosts busy."""
    _host_with_steal(monkeypatch, pct)
    res = _run(pytester)
    res.assert_outcomes(passed=1, failed=2)
    assert "NOT JUDGED" not in res.stdout.str()


def test_without_steal_counters_a_failure_is_a_failure(pytester, monkeypatch):
    """Off Linux there is no /proc/stat: nothing is excused, and the table says so."""
    monkeypatch.setattr(gate, "cpu_times", lambda: None)
    monkeypatch.setattr(gate, "_SEEN", [])
    res = _run(pytester)
    res.assert_outcomes(passed=1, failed=2)
    res.stdout.fnmatch_lines(
        ["*2 of 2 judged; steal during them unknown (no /proc/stat), 0 above the 5 % limit*",
         "FAILED (steal unknown): test_inner.py::test_late_loop"]
    )  # fmt: skip
