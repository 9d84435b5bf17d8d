"""Training configs: presets of every kind, the paper's recipe recorded, round trips."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

import train.language.config as C
from rgd.config import preset, presets_for

KINDS = ("train.autoencoder", "train.generator", "train.evaluator", "train.all_language",
         "eval.generation")  # fmt: skip


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_has_the_three_presets(kind):
    assert presets_for(kind) == ["default", "paper", "quick"]


def test_paper_preset_records_the_recipe():
    g = preset("train.generator", "paper")
    assert g.net.head_depth == 16 and g.net.head_width == 1792 and g.net.head_batch_mul == 4
    assert g.ema_decay == 0.9999 and g.warmup_steps == 2000 and g.lr == 2e-4
    assert g.batch_size == 64 and g.lr_milestones == (50_000,)
    a = preset("train.autoencoder", "paper")
    assert a.net.width == 512 and a.window_frames == 64 and a.betas == (0.9, 0.99)


def test_default_generator_keeps_the_16_block_head():
    assert preset("train.generator", "default").net.head_depth == 16


def test_round_trip_and_validation(tmp_path):
    cfg = preset("train.evaluator", "quick", out=str(tmp_path / "ev"))
    cfg.save(tmp_path / "c.json")
    assert C.EvaluatorTrainConfig.load(tmp_path / "c.json") == cfg
    with pytest.raises(ValidationError):
        preset("train.autoencoder", "quick", window_frames=30)  # not a multiple of 4
    with pytest.raises(ValidationError):
        preset("train.generator", "quick", bogus=1)
    assert "Global batch" in C.TrainCommon.help("batch_size")
