"""``rgd train teacher`` as a user runs it: help, a run, SIGTERM, --resume."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import pytest
import typer

from tests.conftest import rgd_exe, wait_for


def test_help_shows_the_config_descriptions():
    r = subprocess.run([*rgd_exe(), "train", "teacher", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "Data folder" in r.stdout and "--resume" in r.stdout


def test_sigterm_checkpoints_and_resume_continues(dataset, tmp_path):
    out = tmp_path / "run"
    args = [*rgd_exe(), "train", "teacher", "--data", str(dataset), "--preset", "quick",
            "--out", str(out), "--quiet"]  # fmt: skip
    p = subprocess.Popen([*args, "--stage1-iters", "500"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        latest = out / "checkpoints" / "latest.json"
        assert wait_for(latest.is_file, timeout=300, step=0.2), "no checkpoint written"
        time.sleep(0.5)
        p.send_signal(signal.SIGTERM)
        stdout, stderr = p.communicate(timeout=300)
    finally:
        p.kill()
    assert p.returncode == 0, stderr
    assert "interrupted" in stdout
    stopped = json.loads(latest.read_text())["iteration"]
    assert 2 <= stopped < 500
    rows = (out / "metrics.jsonl").read_text().splitlines()
    assert json.loads(rows[-1])["iteration"] == stopped
    r = subprocess.run([*args, "--resume", "--stage1-iters", str(stopped + 1),
                        "--stage2-iters", "0"], capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert f"finished at iteration {stopped + 1}:" in r.stdout
    assert "best held-out success" in r.stdout and (out / "best_teacher.pt").is_file()
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["iteration"] == stopped + 1


def test_resume_without_a_checkpoint_is_a_clear_error(dataset, tmp_path):
    r = subprocess.run(
        [*rgd_exe(), "train", "teacher", "--data", str(dataset), "--preset", "quick",
         "--out", str(tmp_path / "none"), "--resume", "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2 and "no checkpoint" in r.stderr


def test_set_overrides_are_recorded_checked_and_refused_on_resume(dataset, tmp_path):
    out = tmp_path / "run"
    args = [*rgd_exe(), "train", "teacher", "--data", str(dataset), "--preset", "quick",
            "--quiet", "--stage2-iters", "0"]  # fmt: skip
    r = subprocess.run([*args, "--out", str(out), "--stage1-iters", "1", "--set",
                        "env.num_envs=3", "--set", "env.termination.schedule=fixed", "--set",
                        "filter.enabled=false"], capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    saved = json.loads((out / "config.json").read_text())
    assert saved["env"]["num_envs"] == 3 and saved["env"]["termination"]["schedule"] == "fixed"
    assert saved["filter"]["enabled"] is False
    r = subprocess.run([*args, "--out", str(out), "--resume", "--set", "env.num_envs=4"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 2 and "a resumed run keeps its own" in r.stderr
    for bad, why in (
        ("env.num_env=3", "num_env"),
        ("nope.x=1", "'nope' is not a config"),
        ("env.num_envs", "expected KEY=VALUE"),
        ("env.num_envs=-1", "num_envs"),
    ):
        r = subprocess.run([*args, "--out", str(tmp_path / "x"), "--set", bad],
                           capture_output=True, text=True)  # fmt: skip
        assert r.returncode == 2 and why in r.stderr, (bad, r.stderr[-500:])
        assert not (tmp_path / "x").exists()


def test_a_resumed_copy_writes_to_itself_not_the_original(tmp_path):
    from rgd.cli.train_teacher import _config

    cfg = _config(tmp_path / "d", "quick", tmp_path / "a", False, {}, None)
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "config.json").write_text(json.dumps(cfg.model_dump(mode="json")))
    assert _config(tmp_path / "d", "quick", copy, True, {}, None).out == str(copy)


def test_a_resume_reads_data_from_the_run_a_new_run_needs_it(tmp_path, capsys):
    from rgd.cli.train_teacher import _config

    cfg = _config(tmp_path / "d", "quick", tmp_path / "a", False, {}, None)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "config.json").write_text(json.dumps(cfg.model_dump(mode="json")))
    assert _config(None, "quick", tmp_path / "a", True, {}, None).data == str(tmp_path / "d")
    with pytest.raises(typer.Exit):
        _config(None, "quick", tmp_path / "b", False, {}, None)
    assert "missing --data: a new run needs it" in capsys.readouterr().err
