"""Test-side judges of real-time outcomes: loop lateness from stamps, misses a stall explains."""

from __future__ import annotations

from rgd.machine_probe import MachineWitness
from tests.witness import lateness, lost_in_any_window, misses_explained, steal_share


def test_lateness_sums_what_each_gap_exceeds_the_period():
    on_time = [0.0, 0.02, 0.04, 0.06, 0.08]
    assert lateness(on_time, 0.02, 0.0, 0.08) < 1e-9
    late = [0.0, 0.02, 0.075, 0.095, 0.135]  # one wake-up 35 ms late, one 20 ms
    assert abs(lateness(late, 0.02, 0.0, 0.135) - 0.055) < 1e-9
    assert abs(lateness(late, 0.02, 0.0, 0.08) - 0.035) < 1e-9  # only the window's own gaps


def test_misses_need_a_witnessed_stall_in_the_window():
    w = MachineWitness()
    w.result = {"gaps": [[10.0, 0.045], [30.0, 0.005]]}
    assert misses_explained(w, 9.0, 11.0, 0.02) == 4  # 45 ms: ceil(2.25) + 1 deadlines
    assert misses_explained(w, 29.0, 31.0, 0.02) == 0  # 5 ms is under half a period
    assert misses_explained(w, 12.0, 20.0, 0.02) == 0


def test_dense_short_stalls_explain_a_long_loop_stall():
    """Steal in many short slices: no gap reaches 20 ms, but a 150 ms stretch lost 110 ms."""
    dense = [[10.0 + 0.015 * k, 0.011] for k in range(10)]  # 110 ms lost in 150 ms
    assert abs(lost_in_any_window(dense, 0.0, 20.0, 0.15) - 0.11) < 1e-9
    quiet = [[5.0, 0.008], [9.0, 0.006], [13.0, 0.009]]  # hiccups seconds apart
    assert lost_in_any_window(quiet, 0.0, 20.0, 0.15) < 0.01
    assert abs(lost_in_any_window([[9.9, 0.2], [10.0, 0.05]], 10.0, 11.0, 0.15) - 0.1) < 1e-9


def test_steal_share_is_none_on_a_quiet_host_and_grows_with_steal():
    assert steal_share(0.0, 150) == 0
    assert steal_share(-0.1, 150) == 0  # counters read a hair apart
    assert steal_share(4.1, 150) == 7  # 6.15 ticks, rounded up
    assert steal_share(0.5, 150) == 1
