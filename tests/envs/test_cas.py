"""Causal adaptive sampling: the update rule and where samples go."""

from __future__ import annotations

import numpy as np
import pytest

from train.envs.cas import CausalAdaptiveSampler
from train.envs.config import CASConfig


def test_update_equals_the_formula_on_a_failure_history():
    cfg = CASConfig(intervals=5, span=2, gamma=0.8, p=0.05)
    cas = CausalAdaptiveSampler(np.array([101, 51]), cfg, frames_left=1)  # 100 / 50 usable
    # clip 0 fails at frame 85 (interval 4), then at frame 30 (interval 1)
    cas.update(0, 85)
    w = np.full(5, 0.2)
    w[2:5] += [0.8**2 * 0.05, 0.8 * 0.05, 0.05]
    w /= w.sum()
    np.testing.assert_allclose(cas.weights[0], w)
    cas.update(0, 30)
    w[0:2] += [0.8 * 0.05, 0.05]
    w /= w.sum()
    np.testing.assert_allclose(cas.weights[0], w)
    np.testing.assert_allclose(cas.weights[1], 0.2)  # the other clip is untouched
    assert cas.failures[0].tolist() == [0, 1, 0, 0, 1]


def test_samples_concentrate_where_failures_were():
    cfg = CASConfig(intervals=10, span=2, gamma=0.8, p=0.05)
    cas = CausalAdaptiveSampler(np.array([501]), cfg)
    for _ in range(60):
        cas.update(0, 420)  # interval 8
    rng = np.random.default_rng(0)
    starts = np.array([cas.sample(0, rng) for _ in range(4000)])
    near = ((starts >= 300) & (starts < 450)).mean()  # intervals 6, 7, 8
    assert near > 0.8
    hist = np.bincount(starts // 50, minlength=10)
    assert hist.argmax() == 8 and hist[7] > hist[6] > hist[5]
    assert starts.max() < 500


def test_disabled_is_uniform_over_the_clip():
    cas = CausalAdaptiveSampler(np.array([201]), CASConfig(enabled=False))
    for _ in range(50):
        cas.update(0, 190)
    rng = np.random.default_rng(1)
    starts = np.array([cas.sample(0, rng) for _ in range(5000)])
    counts = np.bincount(starts // 20, minlength=10)
    assert counts.min() > 400 and counts.max() < 600
    # the weights still follow the failures (what CAS would have drawn), and the log says
    # they did not pick the start frames
    stats = cas.stats()
    assert stats["sampling"] == 0.0 and stats["max_weight"] > 0.2  # uniform: 0.1
    assert CausalAdaptiveSampler(np.array([201]), CASConfig()).stats()["sampling"] == 1.0


def test_short_clips_and_state_round_trip():
    cas = CausalAdaptiveSampler(np.array([4, 30]), CASConfig(intervals=10), frames_left=2)
    rng = np.random.default_rng(2)
    assert all(0 <= cas.sample(0, rng) < 2 for _ in range(100))
    cas.update(1, 27)
    other = CausalAdaptiveSampler(np.array([4, 30]), CASConfig(intervals=10), frames_left=2)
    other.load_state_dict(cas.state_dict())
    np.testing.assert_array_equal(other.weights, cas.weights)
    with pytest.raises(ValueError):
        CausalAdaptiveSampler(np.array([4]), CASConfig()).load_state_dict(cas.state_dict())
