"""The training loop: exact resume after SIGTERM, refusal of another config, the NaN stop,
no silent overwrite, the learning-rate schedule."""

from __future__ import annotations

import json
import os
import signal

import pytest
import torch

from tests.train_language.conftest import small
from train.language.autoencoder import run_train_autoencoder
from train.language.checkpoint import ConfigMismatch, latest_checkpoint, load_checkpoint
from train.language.config import AutoencoderTrainConfig
from train.language.loop import TrainingStopped, lr_at


def _losses(run) -> dict[int, float]:
    rows = [json.loads(x) for x in (run / "train_log.jsonl").read_text().splitlines()]
    return {r["step"]: r["train/loss"] for r in rows if "train/loss" in r}


def _ae(out, data, **kw):
    return small("train.autoencoder", out, data, **{"steps": 6, "batch_size": 8,
                                                    "window_frames": 32, **kw})  # fmt: skip


def test_resume_after_sigterm_gives_the_same_next_losses(tiny_data, tmp_path):
    full = run_train_autoencoder(_ae(tmp_path / "a", tiny_data))
    assert full["status"] == "done" and full["step"] == 6

    def term_at_3(step, model):
        if step == 3:
            os.kill(os.getpid(), signal.SIGTERM)

    cut = run_train_autoencoder(_ae(tmp_path / "b", tiny_data), hooks=[term_at_3])
    assert cut["status"] == "interrupted" and cut["step"] == 3
    assert latest_checkpoint(tmp_path / "b").name == "ckpt_0000003.pt"
    again = run_train_autoencoder(_ae(tmp_path / "b", tiny_data), resume=True)
    assert again["resumed"] and again["step"] == 6
    a, b = _losses(tmp_path / "a"), _losses(tmp_path / "b")
    assert list(b) == [1, 2, 3, 4, 5, 6]
    assert b[4] == a[4] and b == a  # bit-identical on one thread
    wa = load_checkpoint(latest_checkpoint(tmp_path / "a"), torch.device("cpu"))["model"]
    wb = load_checkpoint(latest_checkpoint(tmp_path / "b"), torch.device("cpu"))["model"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    saved = AutoencoderTrainConfig.load(tmp_path / "b" / "config.json")
    assert saved.data == str(tiny_data.resolve()) and saved.net.feature_dim == 263


def test_resume_with_another_config_names_the_difference(tiny_data, tmp_path):
    run_train_autoencoder(_ae(tmp_path / "r", tiny_data, steps=2))
    with pytest.raises(ConfigMismatch, match=r"lr: 0\.001 in the checkpoint, 0\.002 now"):
        run_train_autoencoder(_ae(tmp_path / "r", tiny_data, steps=4, lr=2e-3), resume=True)
    with pytest.raises(ConfigMismatch, match=r"net\.width: 64 in the checkpoint, 32 now"):
        net = {**_ae(tmp_path / "r", tiny_data).net.model_dump(), "width": 32}
        run_train_autoencoder(_ae(tmp_path / "r", tiny_data, net=net), resume=True)
    # more steps is not a different config: the run continues
    assert run_train_autoencoder(_ae(tmp_path / "r", tiny_data, steps=3), resume=True)["step"] == 3


def test_resuming_a_finished_run_changes_nothing(tiny_data, tmp_path):
    first = run_train_autoencoder(_ae(tmp_path / "f", tiny_data, steps=2))
    before = (tmp_path / "f" / "model.pt").stat().st_mtime_ns
    again = run_train_autoencoder(_ae(tmp_path / "f", tiny_data, steps=2), resume=True)
    assert again["status"] == "done" and again["step"] == 2 and again["last"] == first["last"]
    assert (tmp_path / "f" / "model.pt").stat().st_mtime_ns == before


def test_refuses_to_overwrite_a_run_without_resume(tiny_data, tmp_path):
    run_train_autoencoder(_ae(tmp_path / "r", tiny_data, steps=1))
    with pytest.raises(FileExistsError, match="--resume"):
        run_train_autoencoder(_ae(tmp_path / "r", tiny_data, steps=1))


def test_nan_loss_stops_with_the_step_and_keeps_the_last_good_checkpoint(tiny_data, tmp_path):
    def poison_at_5(step, model):  # after the step-4 checkpoint
        if step == 5:
            with torch.no_grad():
                next(model.parameters()).fill_(float("nan"))

    cfg = _ae(tmp_path / "n", tiny_data, checkpoint_every=2)
    with pytest.raises(TrainingStopped, match=r"at step 6; .*ckpt_0000004\.pt"):
        run_train_autoencoder(cfg, hooks=[poison_at_5])
    ck = load_checkpoint(latest_checkpoint(tmp_path / "n"), torch.device("cpu"))
    assert ck["step"] == 4
    assert all(torch.isfinite(v).all() for v in ck["model"].values() if v.is_floating_point())


def test_learning_rate_schedule():
    base = {"steps": 100, "lr": 1.0, "warmup_steps": 10, "lr_min_ratio": 0.0}
    cos = AutoencoderTrainConfig(**base)
    assert lr_at(5, cos) == pytest.approx(0.5) and lr_at(10, cos) == pytest.approx(1.0)
    assert lr_at(55, cos) == pytest.approx(0.5) and lr_at(100, cos) == pytest.approx(0.0)
    step = AutoencoderTrainConfig(**base, lr_schedule="step", lr_milestones=(50,), lr_decay=0.1)
    assert lr_at(50, step) == 1.0 and lr_at(51, step) == pytest.approx(0.1)
