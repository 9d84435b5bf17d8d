"""Data-parallel training under torchrun with 2 CPU ranks (gloo)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO


def _torchrun(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           "--nproc-per-node", "2", *args]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)


def test_two_ranks_keep_identical_parameters(dataset, tmp_path):
    r = _torchrun(str(REPO / "tests" / "teacher" / "dist_worker.py"), str(dataset), str(tmp_path))
    assert r.returncode == 0, r.stderr[-3000:]
    v = json.loads((tmp_path / "dist.json").read_text())
    assert v["world"] == 2
    assert v["params_equal"] and v["norm_equal"]
    assert v["obs_differ"]  # each rank steps its own environments
    assert v["params_moved"]
    assert v["env_steps"] == 2 * 2 * 8 * 16  # iterations x ranks x envs x steps


@pytest.mark.slow
def test_cli_under_torchrun(dataset, tmp_path):
    out = tmp_path / "run"
    r = _torchrun("-m", "rgd.cli", "train", "teacher", "--data", str(dataset), "--preset",
                  "quick", "--out", str(out), "--quiet", "--stage1-iters", "2",
                  "--stage2-iters", "1")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 3  # rank 0 logs once per iteration
    assert (out / "checkpoints" / "ckpt_000003.rank1.pt").is_file()
    assert (out / "teacher.pt").is_file()


@pytest.mark.slow
def test_batch_schedule_under_torchrun(dataset, tmp_path):
    # each rank grows its envs at the same iteration, from the best networks rank 0 wrote
    out = tmp_path / "run"
    r = _torchrun("-m", "rgd.cli", "train", "teacher", "--data", str(dataset), "--preset",
                  "quick", "--out", str(out), "--quiet", "--stage1-iters", "3",
                  "--stage2-iters", "0", "--set", "eval_every=1",
                  "--set", "batch_schedule=[[2, 12]]")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [row["batch/num_envs"] for row in rows] == [8, 8, 12]
    assert rows[-1]["perf/env_steps"] == 2 * (8 + 8 + 12) * 16  # ranks x envs x steps
