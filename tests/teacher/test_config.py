"""Presets: the paper's hyperparameters, and configs that must be consistent."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from policies.config import TeacherConfig
from rgd.config import preset, presets_for
from train.teacher.config import TeacherTrainConfig


def test_presets_exist():
    assert presets_for("train.teacher") == ["default", "paper", "quick"]


def test_paper_preset_is_the_paper():
    c = preset("train.teacher", "paper")
    p = c.ppo
    assert (p.gamma, p.clip, p.entropy_coef, p.max_grad_norm) == (0.99, 0.2, 0.005, 1.0)
    assert (p.epochs, p.minibatches, p.value_coef, p.lr, p.schedule) == (5, 4, 1.0, 1e-4, "fixed")
    assert c.net.num_experts == 5 and c.net.actor_hidden == (512, 256, 128)
    assert c.net.critic_hidden == (512, 256, 128)
    e = c.env
    assert e.dr.friction == (0.5, 2.2) and e.dr.kp_scale == (0.75, 1.25)
    assert e.dr.latency_ms == (20.0, 40.0) and e.dr.push_interval_s == 8.0
    assert e.dr.push_vel == 0.5 and e.termination.start_m == 1.5
    assert (e.cas.gamma, e.cas.p) == (0.8, 0.005)
    assert c.filter.threshold == 0.6
    assert e.sim.physics_dt == 0.002 and e.sim.lowlevel_hz == 500.0


def test_default_is_moe_and_saved_config_round_trips(tmp_path):
    c = preset("train.teacher", "default")
    assert c.net.num_experts == 5 and c.env.residual
    assert TeacherTrainConfig.load(c.save(tmp_path / "c.json")) == c


def test_inconsistent_history_is_refused():
    c = preset("train.teacher", "quick")
    bad = {**c.model_dump(), "net": TeacherConfig(proprio_history=3).model_dump()}
    with pytest.raises(ValidationError, match="proprio_history"):
        TeacherTrainConfig.model_validate(bad)
