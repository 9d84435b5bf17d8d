"""Data-parallel training: 2 CPU ranks (gloo, DDP) agree with each other and with one
process on the same global batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import torch

from policies.autoencoder import MotionAutoencoder
from tests.conftest import REPO
from tests.train_language.conftest import small
from train.language.autoencoder import run_train_autoencoder


def _torchrun(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           "--nproc-per-node", "2", *args]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)


def test_two_ranks_match_each_other_and_one_process(tiny_data, tmp_path):
    r = _torchrun(str(REPO / "tests" / "train_language" / "ddp_worker.py"), str(tiny_data),
                  str(tmp_path))  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    w0 = torch.load(tmp_path / "rank0.pt")
    w1 = torch.load(tmp_path / "rank1.pt")
    assert all(torch.equal(w0[k], w1[k]) for k in w0)  # DDP keeps the ranks identical

    ref = {}

    def keep(step, model):
        if step == 4:
            ref.update({k: v.detach().clone() for k, v in model.state_dict().items()})

    cfg = small("train.autoencoder", tmp_path / "single", tiny_data, steps=4, batch_size=8,
                window_frames=32)  # fmt: skip
    run_train_autoencoder(cfg, hooks=[keep])
    gap = max(float((ref[k] - w0[k]).abs().max()) for k in ref)
    assert gap < 1e-5, gap  # same global batch: same weights up to float reduction order
    torch.manual_seed(cfg.seed)
    init = MotionAutoencoder(cfg.net.model_copy(update={"feature_dim": 263})).state_dict()
    moved = max(float((ref[k] - init[k]).abs().max()) for k in ref if k in init)
    assert moved > 100 * gap  # the steps did change the weights
    rows = [json.loads(x) for x in (tmp_path / "run" / "train_log.jsonl").read_text().splitlines()]
    single = [json.loads(x) for x in (tmp_path / "single" / "train_log.jsonl").read_text()
              .splitlines()]  # fmt: skip
    assert [x["step"] for x in rows if "train/loss" in x] == [1, 2, 3, 4]  # rank 0 logs once
    for a, b in zip(rows, single, strict=True):
        if "train/loss" in a:
            assert abs(a["train/loss"] - b["train/loss"]) < 1e-5
