"""Failure-weighted clip draws: the EMA, the weights it implies, where samples go, and the
env feeding it each finished episode."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from sim.g1_motion import MotionFileError
from train.envs.clip_sampling import ClipSampler, check_family_weights, family_multipliers
from train.envs.config import ClipFailureConfig, DRConfig, TerminationConfig, TrackingEnvConfig
from train.envs.tracking_env import TrackingEnv

LENGTHS = np.array([100, 300, 100])


def test_the_rate_is_an_ema_and_the_weights_follow_it():
    s = ClipSampler(LENGTHS, "failure", ClipFailureConfig(ema=0.1, floor=0.2, initial_rate=0.5))
    s.update(0, True)
    s.update(0, True)
    s.update(2, False)
    assert s.fail_rate[0] == pytest.approx(0.5 + 0.1 * 0.5 + 0.1 * (1 - 0.55))
    assert s.fail_rate[1] == 0.5 and s.fail_rate[2] == pytest.approx(0.45)
    w = LENGTHS * (0.2 + s.fail_rate)
    np.testing.assert_allclose(s.probs(), w / w.sum())


def test_samples_go_to_the_clip_that_keeps_failing():
    s = ClipSampler(LENGTHS, "failure", ClipFailureConfig())
    for _ in range(200):
        s.update(0, True)  # the short clip always fails, the others never
        s.update(1, False)
        s.update(2, False)
    counts = np.bincount([s.sample(np.random.default_rng(k)) for k in range(3000)], minlength=3)
    # 100 x 1.1 against 300 x 0.1 and 100 x 0.1: about 0.73, 0.2, 0.07
    assert counts[0] > 0.65 * 3000 and counts[0] > 3 * counts[1] > 3 * counts[2]
    assert s.stats()["max_boost"] == pytest.approx(s.probs()[0] / 0.2)


@pytest.mark.parametrize(
    "weighting, expect", [("duration", LENGTHS / 500), ("uniform", [1 / 3] * 3)]
)
def test_fixed_weightings_ignore_failures(weighting, expect):
    s = ClipSampler(LENGTHS, weighting, ClipFailureConfig())
    for _ in range(50):
        s.update(0, True)
    np.testing.assert_allclose(s.probs(), expect)


def test_the_env_reports_each_finished_episode_and_keeps_the_rates(lib):
    term = TerminationConfig(start_m=0.05, end_m=0.05, schedule="fixed")
    cfg = TrackingEnvConfig(
        num_envs=1, nthread=1, dr=DRConfig(enabled=False), termination=term,
        clip_weighting="failure",
    )  # fmt: skip
    env = TrackingEnv(cfg, lib)
    env.set_fixed_starts([(0, 0)])
    env.reset()
    env.batch.push(0, np.array([3.0, 0.0, 0.0]))  # key bodies leave 5 cm: a failure
    for _ in range(10):
        if env.step(np.zeros((1, 23))).terminated[0]:
            break
    a = cfg.clip_failure.ema
    assert env.clips.fail_rate[0] == pytest.approx(0.5 + a * 0.5)
    assert (env.clips.fail_rate[1:] == 0.5).all()
    other = TrackingEnv(cfg, lib)
    other.load_state_dict(env.state_dict())
    np.testing.assert_array_equal(other.clips.fail_rate, env.clips.fail_rate)
    env.close()
    other.close()


@pytest.mark.parametrize("weighting", ["duration", "uniform", "failure"])
def test_family_weights_multiply_each_weighting(weighting):
    plain = ClipSampler(LENGTHS, weighting, ClipFailureConfig())
    s = ClipSampler(LENGTHS, weighting, ClipFailureConfig(), np.array([4.0, 1.0, 1.0]))
    w = plain.probs() * [4.0, 1.0, 1.0]
    np.testing.assert_allclose(s.probs(), w / w.sum())


def test_the_env_weights_the_named_family_and_leaves_the_others(lib):
    assert family_multipliers(["wave", "squat"], {"wave": 3.0}).tolist() == [3.0, 1.0]
    cfg = TrackingEnvConfig(num_envs=1, nthread=1, dr=DRConfig(enabled=False),
                            clip_family_weights={"wave": 3.0})  # fmt: skip
    env = TrackingEnv(cfg, lib)
    w = lib.length * np.where(np.array(lib.families) == "wave", 3.0, 1.0)
    np.testing.assert_allclose(env.clips.probs(), w / w.sum())
    env.close()


def test_a_family_weight_must_be_positive_and_name_a_family_with_clips(lib):
    with pytest.raises(ValidationError, match="greater than 0"):
        TrackingEnvConfig(clip_family_weights={"wave": 0.0})
    with pytest.raises(MotionFileError, match=r"\['spin'\] to weight.*squat"):
        check_family_weights({"spin": 2.0, "wave": 2.0}, lib.families, "data")
