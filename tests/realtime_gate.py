"""Real-time tests on a host that cannot keep real time: a test marked ``realtime`` that fails
while the hypervisor took more than ``NOISY_STEAL_PCT`` of the machine's CPU time (``/proc/stat``
steal, time no process here could run whatever its priority; ``steal_is_noisy``, the verdict
rgd's own reports give) is reported as not judged (xfail, with the figure and the failure),
and the session ends with a table of what was judged. On a host at or below the limit a
failure is a failure. Loaded by ``tests/conftest.py``."""

from __future__ import annotations

import pytest

from rgd.machine_probe import NOISY_STEAL_PCT, cpu_times, steal_is_noisy, steal_pct

# Official CI hosts stole 49 % in one run; in another the sim applied commands 208 ms after the
# state they answered; a clean-clone run here failed three no-fault cases at 1-16 % steal with
# no probe stall over 20 ms (dense steal the witness cannot see). The limit is the one above
# which rgd's own reports call a host busy; the witness rules in tests.witness judge at or below it.
_STEAL = pytest.StashKey["float | None"]()
_SEEN: list[tuple[str, str, float | None, str]] = []  # (test, outcome, steal %, failure)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    before = cpu_times()
    yield
    item.stash[_STEAL] = steal_pct(before, cpu_times())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    rep = (yield).get_result()
    if call.when != "call" or item.get_closest_marker("realtime") is None:
        return
    steal = item.stash.get(_STEAL, None)
    if rep.failed and steal_is_noisy(steal):
        last = str(rep.longrepr).strip().splitlines()[-1][:160] if rep.longrepr else ""
        rep.outcome = "skipped"
        rep.wasxfail = (
            f"not judged: the host was unfit for real time during this test ({steal:.0f} % CPU "
            f"steal, limit {NOISY_STEAL_PCT:.0f} %); it failed with: {last}"
        )
        _SEEN.append((item.nodeid, "not judged", steal, str(rep.longrepr)))
    else:
        _SEEN.append((item.nodeid, rep.outcome, steal, ""))


def pytest_terminal_summary(terminalreporter):
    if not _SEEN:
        return
    tr = terminalreporter
    tr.section("real-time tests and the host's CPU steal")
    steals = [s for _, _, s, _ in _SEEN if s is not None]
    judged = sum(o != "not judged" for _, o, _, _ in _SEEN)
    span = f"{min(steals):.0f}-{max(steals):.0f} %" if steals else "unknown (no /proc/stat)"
    busy = sum(steal_is_noisy(s) for s in steals)  # passed there: judged, but on a busy host
    tr.line(f"{judged} of {len(_SEEN)} judged; steal during them {span}, "
            f"{busy} above the {NOISY_STEAL_PCT:.0f} % limit")  # fmt: skip
    for nodeid, outcome, steal, failure in _SEEN:
        if outcome == "failed":
            tr.line(f"FAILED ({_steal_words(steal)}): {nodeid}")
        if outcome == "not judged":  # the end of the failure, so the log still says what broke
            tr.line(f"NOT JUDGED ({_steal_words(steal)}): {nodeid}")
            for line in failure.splitlines()[-12:]:
                tr.line(f"    {line[:400]}")


def _steal_words(steal: float | None) -> str:
    return "steal unknown" if steal is None else f"{steal:.0f} % steal"
