"""Balanced steps: the pelvis onto the linear inverted pendulum whose ZMP follows the
stance foot, so the retargeted G1 steps are ones it can balance."""

from __future__ import annotations

import numpy as np
import pytest

from sim.retarget.api import prepare, retarget
from sim.retarget.balance import lipm_com, step_window, zmp_reference
from sim.retarget.config import RetargetConfig
from tests.retarget import motions as mo
from train.retarget.config import StabilityConfig
from train.retarget.stability import support_distance

BALANCED = RetargetConfig(balance="lipm")


def _contacts(*runs: tuple[str, int]) -> np.ndarray:
    code = {"LR": (True, True), "L": (True, False), "R": (False, True)}
    return np.array([code[k] for k, n in runs for _ in range(n)])


def test_the_zmp_goes_from_the_feet_midpoint_to_each_stance_foot_and_back():
    c = _contacts(("LR", 40), ("L", 10), ("LR", 4), ("R", 10), ("LR", 40))
    ankles = np.tile([[0.0, 0.13], [0.0, -0.13]], (len(c), 1, 1))
    p = zmp_reference(ankles, c, fps=50.0)
    np.testing.assert_allclose(p[40:50], np.tile([0.0, 0.13], (10, 1)))
    np.testing.assert_allclose(p[54:64], np.tile([0.0, -0.13], (10, 1)))
    np.testing.assert_allclose(p[:20, 1], 0.0)  # standing, more than RAMP_S before: midpoint
    assert 0.0 < p[30, 1] < 0.13 and p[51, 1] > p[52, 1] > p[53, 1]  # linear in between
    np.testing.assert_allclose(p[-15:, 1], 0.0)
    assert zmp_reference(ankles, _contacts(("LR", len(c))), 50.0) is None
    w = step_window(c, 50.0)
    assert w[0] == 0.0 and np.all(w[40:64] == 1.0) and 0.0 < w[30] < 1.0 and w[-1] == 0.0


def test_the_com_is_the_bounded_pendulum_solution_for_that_zmp():
    fps, omega = 50.0, 3.8
    t = np.arange(400) / fps
    p = np.stack([0.3 * t, 0.13 * np.sign(np.sin(np.pi * t / 0.6))], axis=1)
    c = lipm_com(p, fps, omega)
    acc = (c[2:] - 2 * c[1:-1] + c[:-2]) * fps**2
    zmp = c[1:-1] - acc / omega**2
    inner = slice(100, 300)  # away from the held edges
    smooth = lipm_com(zmp, fps, 40.0)  # the kernel's discretization, far under a step
    assert np.abs(smooth[inner] - p[1:-1][inner]).mean() < 0.01
    assert np.abs(c[inner, 1]).max() < 0.13  # it sways towards each foot, never past it


def test_a_balanced_walk_keeps_its_zmp_on_the_soles_and_its_feet_where_they_were():
    joints = mo.walk(5.0)
    plain, tg0 = retarget(joints, mo.FPS, return_targets=True)
    bal, tg1 = retarget(joints, mo.FPS, cfg=BALANCED, return_targets=True)
    out = {}
    for k, m in (("plain", plain), ("balanced", bal)):
        d, _ = support_distance(m, StabilityConfig(point="zmp"))
        out[k] = float(np.mean(d[np.isfinite(d)] > 0.05))
    assert out["plain"] > 0.3 and out["balanced"] < 0.05, out
    np.testing.assert_array_equal(tg1.ankle, tg0.ankle)
    assert bal.meta["keybody_err_mean"] < 0.02 and bal.meta["scale"]["balance_shift_max"] > 0.02
    assert bal.meta["scale"]["balance_capped_share"] == 0.0  # a walk's shift is under the cap


def test_the_shift_is_cut_to_its_cap():
    """A cap under what the walk needs: the pelvis moves that far and no further, in the
    same direction, and the meta says how much of the clip was cut."""
    joints = mo.walk(5.0)
    free = prepare(joints, mo.FPS, BALANCED)
    cut = prepare(joints, mo.FPS, RetargetConfig(balance="lipm", balance_max_shift_m=0.03))
    plain = prepare(joints, mo.FPS, RetargetConfig())
    d_free, d_cut = free.pelvis_pos - plain.pelvis_pos, cut.pelvis_pos - plain.pelvis_pos
    n_free, n_cut = np.linalg.norm(d_free, axis=1), np.linalg.norm(d_cut, axis=1)
    assert n_free.max() > 0.05 and n_cut.max() == pytest.approx(0.03)
    np.testing.assert_allclose(n_cut, np.minimum(n_free, 0.03), atol=1e-12)
    big = n_free > 0.03
    np.testing.assert_allclose(d_cut[big] / n_cut[big, None], d_free[big] / n_free[big, None])
    assert cut.scale["balance_capped_share"] == pytest.approx(big.mean())


def test_a_clip_without_steps_is_left_as_it_is():
    joints = mo.raise_left_arm(2.0)
    a = prepare(joints, mo.FPS, RetargetConfig())
    b = prepare(joints, mo.FPS, BALANCED)
    np.testing.assert_array_equal(a.pelvis_pos, b.pelvis_pos)
    np.testing.assert_array_equal(a.hand, b.hand)


def test_balance_is_off_by_default_and_checked():
    assert RetargetConfig().balance == "none"
    with pytest.raises(ValueError, match="balance"):
        RetargetConfig(balance="zmp")
    with pytest.raises(ValueError, match="balance_max_shift_m"):
        RetargetConfig(balance="lipm", balance_max_shift_m=0.0)
