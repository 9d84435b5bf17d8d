"""The termination curriculum anneals as configured."""

from __future__ import annotations

import pytest

from train.envs.config import TerminationConfig
from train.envs.curriculum import TerminationCurriculum


def test_linear_schedule():
    c = TerminationCurriculum(
        TerminationConfig(start_m=1.5, end_m=0.3, schedule="linear", anneal_iters=4)
    )
    assert c.threshold == 1.5
    got = [c.update(0.9) for _ in range(6)]
    assert got == pytest.approx([1.2, 0.9, 0.6, 0.3, 0.3, 0.3])


def test_adaptive_tightens_on_success_and_loosens_on_failure():
    cfg = TerminationConfig(start_m=1.5, end_m=0.3, schedule="adaptive", decay=0.9, target_fail=0.1)
    c = TerminationCurriculum(cfg)
    assert c.update(0.05) == pytest.approx(1.35)
    assert c.update(0.05) == pytest.approx(1.215)
    assert c.update(0.15) == pytest.approx(1.215)  # between target and 2x target: hold
    assert c.update(None) == pytest.approx(1.215)  # no episode finished: hold
    assert c.update(0.5) == pytest.approx(1.35)
    for _ in range(100):
        c.update(0.0)
    assert c.threshold == pytest.approx(0.3)
    for _ in range(100):
        c.update(1.0)
    assert c.threshold == pytest.approx(1.5)


def test_fixed_and_bad_config():
    c = TerminationCurriculum(TerminationConfig(schedule="fixed", start_m=1.0, end_m=0.5))
    assert c.update(0.0) == 1.0
    with pytest.raises(ValueError):
        TerminationConfig(start_m=0.3, end_m=1.5)
