"""The CLI: help from the configs, one-line errors on bad input, and (slow) the issue's
acceptance commands and the commands under torchrun."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO, rgd_exe


def _rgd(*args: str, timeout: float = 600, cwd=REPO) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([*rgd_exe(), *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, env=env)  # fmt: skip


def test_help_comes_from_the_configs():
    r = _rgd("train", "generator", "--help")
    assert r.returncode == 0 and "Trained autoencoder run" in r.stdout
    r = _rgd("eval", "generation", "--help")
    assert r.returncode == 0 and "Replications" in r.stdout


def test_bad_data_folder_is_a_one_line_error(tmp_path):
    r = _rgd("train", "autoencoder", "--data", str(tmp_path / "nope"), "--out",
             str(tmp_path / "run"), "--preset", "quick", "--quiet")  # fmt: skip
    assert r.returncode == 2 and "no such dataset folder" in r.stderr
    (tmp_path / "empty").mkdir()
    r = _rgd("train", "evaluator", "--data", str(tmp_path / "empty"), "--out",
             str(tmp_path / "run"), "--preset", "quick", "--quiet")  # fmt: skip
    assert r.returncode == 2 and "new_joint_vecs: missing" in r.stderr


def test_generator_without_a_trained_autoencoder(tiny_data, tmp_path):
    r = _rgd("train", "generator", "--data", str(tiny_data), "--autoencoder",
             str(tmp_path / "no_ae"), "--out", str(tmp_path / "g"), "--preset", "quick",
             "--quiet")  # fmt: skip
    assert r.returncode == 2 and "model.pt: missing" in r.stderr


def test_resume_with_another_preset_names_the_difference(tiny_data, tmp_path):
    out = str(tmp_path / "ae")
    r = _rgd("train", "autoencoder", "--data", str(tiny_data), "--out", out, "--preset",
             "quick", "--steps", "2", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "done at step 2" in r.stdout
    r = _rgd("train", "autoencoder", "--data", str(tiny_data), "--out", out, "--preset",
             "default", "--steps", "3", "--resume", "--quiet")  # fmt: skip
    assert r.returncode == 2 and "refusing to resume" in r.stderr and "net.width" in r.stderr
    r = _rgd("train", "autoencoder", "--data", str(tiny_data), "--out", out, "--steps", "3",
             "--resume", "--quiet")  # fmt: skip
    assert r.returncode == 0 and "done at step 3" in r.stdout, r.stderr


def test_set_overrides_a_field_and_refuses_an_unknown_one(tiny_data, tmp_path):
    out = tmp_path / "ae"
    sets = ("--set", "net.width=24", "--set", "lr=0.002")
    r = _rgd("train", "autoencoder", "--data", str(tiny_data), "--out", str(out), "--preset",
             "quick", "--steps", "1", "--quiet", *sets)  # fmt: skip
    assert r.returncode == 0, r.stderr
    saved = json.loads((out / "config.json").read_text())
    assert saved["net"]["width"] == 24 and saved["lr"] == 0.002
    r = _rgd("train", "autoencoder", "--data", str(tiny_data), "--out", str(tmp_path / "x"),
             "--preset", "quick", "--quiet", "--set", "net.widht=24")  # fmt: skip
    assert r.returncode == 2 and "widht" in r.stderr and not (tmp_path / "x").exists()


@pytest.mark.slow
def test_acceptance_all_language_then_eval(tmp_path):
    """The issue's acceptance: the quick chain, then the evaluation with 2 replications."""
    out = tmp_path / "r"
    r = _rgd("train", "all-language", "--preset", "quick", "--out", str(out), "--quiet",
             timeout=1800)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "artifact" / "manifest.json").is_file()
    r = _rgd("eval", "generation", "--generator", str(out / "generator"), "--evaluator",
             str(out / "evaluator"), "--replications", "2", "--quiet", timeout=1800)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "| Ground Truth |" in r.stdout and "| rgd generator |" in r.stdout
    res = json.loads((out / "generator" / "eval" / "generation_eval.json").read_text())
    for row in ("ground_truth", "generator"):
        for m in ("r_precision_top3", "fid", "mm_dist", "diversity"):
            assert isinstance(res[row][m], float)


@pytest.mark.slow
def test_cli_under_torchrun(tiny_data, tmp_path):
    """The three trainers through the CLI with 2 CPU ranks (the generator has a parameter
    only cross-attention uses: DDP must not wait for its gradient)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    base = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node",
            "2", "-m", "rgd.cli", "train"]  # fmt: skip
    common = ["--data", str(tiny_data), "--preset", "quick", "--steps", "4", "--batch-size", "8",
              "--quiet"]  # fmt: skip
    stages = {"autoencoder": [], "evaluator": [],
              "generator": ["--autoencoder", str(tmp_path / "autoencoder")]}  # fmt: skip
    for stage, extra in stages.items():
        out = tmp_path / stage
        cmd = [*base, stage, *common, "--out", str(out), *extra]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=REPO)
        assert r.returncode == 0, r.stderr[-3000:]
        assert r.stdout.count(f"rgd train {stage}: done at step 4") == 1  # rank 0 reports
        assert (out / "model.pt").is_file() and (out / "checkpoints" / "ckpt_0000004.pt").is_file()
