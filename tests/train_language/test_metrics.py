"""The generation metrics against values computed by hand on small fixed embeddings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from train.language.metrics import (
    distance_matrix,
    diversity,
    fid,
    mean_interval,
    multimodality,
    nearest_centroid,
    r_precision,
)

TEXT = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
MOTION = np.array([[1.0, 0.0], [0.0, 10.5], [10.0, 1.0]])


def test_distance_matrix():
    d = distance_matrix(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0], [0.0, 1.0]]))
    assert d.tolist() == [[5.0, 1.0]]


def test_r_precision_and_mm_dist_by_hand():
    # text 0: own motion nearest (1 vs 10.5, 10.05)      -> top-1 hit
    # text 1: own motion third (9 and 1 are nearer than 14.5) -> top-3 only
    # text 2: own motion third (10.05 and 0.5 nearer than 13.45) -> top-3 only
    top, mm, hits = r_precision(TEXT, MOTION, batch=3)
    assert top == pytest.approx([1 / 3, 1 / 3, 1.0])
    assert mm == pytest.approx((1.0 + 14.5 + math.sqrt(181.0)) / 3)
    assert hits.tolist() == [[1, 1, 1], [0, 0, 1], [0, 0, 1]]


def test_r_precision_drops_the_incomplete_last_pool():
    text = np.vstack([TEXT, [[5.0, 5.0]]])
    motion = np.vstack([MOTION, [[50.0, 50.0]]])
    top, mm, hits = r_precision(text, motion, batch=3)
    assert top == pytest.approx([1 / 3, 1 / 3, 1.0]) and np.isnan(hits[3]).all()
    with pytest.raises(ValueError):
        r_precision(TEXT, MOTION, batch=4)


def test_perfect_retrieval_and_its_mm_dist():
    x = np.eye(32) * 3.0
    top, mm, _ = r_precision(x, x + 0.01, batch=32)
    assert top.tolist() == [1.0, 1.0, 1.0] and mm == pytest.approx(0.01 * math.sqrt(32))


def test_fid_identical_sets_is_zero_and_known_cases():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 6))
    assert abs(fid(x, x)) < 1e-8
    shift = np.array([1.0, 2.0, 0.0, 0.0, 0.0, 2.0])
    assert fid(x, x + shift) == pytest.approx(9.0, abs=1e-6)  # same covariance: |shift|^2
    xc = x - x.mean(0)
    # b = 2a: Tr(S + 4S - 2 sqrt(4 S^2)) = Tr(S)
    assert fid(xc, 2.0 * xc) == pytest.approx(np.trace(np.cov(xc, rowvar=False)), rel=1e-6)


def test_diversity_by_hand():
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    rng = np.random.default_rng(3)
    i = rng.choice(3, 3, replace=False)
    j = rng.choice(3, 3, replace=False)
    expect = np.mean([5.0 * abs(int(a) - int(b)) for a, b in zip(i, j, strict=True)])
    assert diversity(pts, 300, np.random.default_rng(3)) == pytest.approx(expect)
    assert diversity(np.ones((10, 4)), 5, np.random.default_rng(0)) == 0.0


def test_multimodality_by_hand():
    # text 0: its motions are 5 apart; text 1: identical motions
    m = np.array([[[0.0, 0.0], [3.0, 4.0]], [[1.0, 1.0], [1.0, 1.0]]])
    rng = np.random.default_rng(1)
    i = rng.choice(2, 2, replace=False)
    j = rng.choice(2, 2, replace=False)
    expect = np.mean([5.0 * (a != b) for a, b in zip(i, j, strict=True)] + [0.0, 0.0])
    assert multimodality(m, 10, np.random.default_rng(1)) == pytest.approx(expect)


def test_mean_interval_is_guo_style():
    mean, half = mean_interval([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(1.96 * math.sqrt(2 / 3) / math.sqrt(3))
    assert mean_interval([0.5, 0.5]) == (0.5, 0.0)


def test_nearest_centroid():
    c = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert nearest_centroid(np.array([[1.0, 1.0], [7.0, 0.0]]), c).tolist() == [0, 1]
