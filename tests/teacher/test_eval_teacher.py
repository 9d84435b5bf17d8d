"""``rgd eval teacher``: a teacher run measured on held-out clips, on rgd sim's physics by
default even when it trained on coarser physics, and on its own physics exactly as the
in-training evaluation measures it."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from tests.conftest import rgd_exe
from tests.teacher.conftest import quick_config
from train.envs.config import TrackingEnvConfig
from train.envs.motion_lib import MotionLibrary
from train.eval_tracking.config import EvalTeacherConfig
from train.eval_tracking.teacher import run_eval_teacher
from train.teacher.checkpoint import load_teacher
from train.teacher.evaluate import evaluate, teacher_act
from train.teacher.runner import run_train_teacher


def train_coarse(dataset, out, **kw) -> None:
    """A quick teacher trained on 5 ms physics with a 200 Hz low level."""
    cfg = quick_config(dataset, out, stage1_iters=2, stage2_iters=0, **kw)
    env = cfg.env.model_dump()
    env["sim"].update(physics_dt=0.005, lowlevel_hz=200.0)
    run_train_teacher(cfg.model_copy(update={"env": TrackingEnvConfig.model_validate(env)}))


@pytest.fixture(scope="module")
def coarse_run(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("coarse") / "run"
    train_coarse(dataset, out, eval_every=0)
    return out


def test_cli_finds_the_data_in_the_run_and_uses_the_sim_physics(coarse_run, tmp_path):
    out = tmp_path / "t.json"
    r = subprocess.run(
        [*rgd_exe(), "eval", "teacher", "--teacher", str(coarse_run), "--preset", "quick",
         "--json", str(out)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    assert res["mode"] == "teacher" and res["split"] == "test" and res["clips"] == 1
    assert (res["physics_dt"], res["lowlevel_hz"]) == (0.002, 500.0)
    assert set(res["families"]) == {"squat_test"} and "squat_test" in r.stdout
    assert 0.0 <= res["success"] <= 1.0 and res["e_mpkpe"] >= 0.0


def test_own_physics_matches_the_in_training_evaluation(coarse_run, dataset):
    res = run_eval_teacher(EvalTeacherConfig(teacher=str(coarse_run), physics="run"))
    assert (res["physics_dt"], res["lowlevel_hz"]) == (0.005, 200.0)
    policy, env = load_teacher(coarse_run)
    lib = MotionLibrary.from_dir(dataset, "test")
    (ref,) = evaluate(teacher_act(policy), lib, TrackingEnvConfig.model_validate(env))
    assert res["success"] == float(ref.success)
    assert res["e_mpkpe"] == pytest.approx(ref.e_mpkpe, abs=1e-9)
    sim = run_eval_teacher(EvalTeacherConfig(teacher=str(coarse_run)))
    assert sim["e_mpjpe"] != pytest.approx(res["e_mpjpe"], abs=1e-9)  # other physics ran


def test_in_training_evaluation_on_sim_physics_is_what_eval_teacher_reports(dataset, tmp_path):
    # eval_physics=sim: best_teacher.pt is picked on the physics rgd eval teacher scores
    train_coarse(dataset, tmp_path, eval_every=2, eval_physics="sim")
    held_out = json.loads((tmp_path / "eval" / "eval_000002.json").read_text())
    assert (held_out["physics_dt"], held_out["lowlevel_hz"]) == (0.002, 500.0)
    # the pick is made on val, so the test clips that score it stay unseen by the choice
    assert [c["name"] for c in held_out["clips"]] == ["squat_val"]
    res = run_eval_teacher(EvalTeacherConfig(teacher=str(tmp_path), split="val"))
    assert held_out["summary"]["success"] == res["success"]
    assert held_out["summary"]["e_mpkpe"] == pytest.approx(res["e_mpkpe"], abs=1e-9)
    own = run_eval_teacher(EvalTeacherConfig(teacher=str(tmp_path), split="val", physics="run"))
    assert own["e_mpkpe"] != pytest.approx(res["e_mpkpe"], abs=1e-9)


def test_latency_option_reaches_the_low_level_and_bad_windows_are_refused(coarse_run, tmp_path):
    base = run_eval_teacher(EvalTeacherConfig(teacher=str(coarse_run)))
    none = run_eval_teacher(EvalTeacherConfig(teacher=str(coarse_run), latency_ms="0"))
    assert base["latency_ms"] == [18.0, 30.0] and none["latency_ms"] == [0.0, 0.0]
    assert none["e_mpjpe"] != pytest.approx(base["e_mpjpe"], abs=1e-9)  # no delay, other run
    out = tmp_path / "t.json"
    r = subprocess.run(
        [*rgd_exe(), "eval", "teacher", "--teacher", str(coarse_run), "--latency", "30:10",
         "--json", str(out), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode != 0 and "MIN <= MAX" in r.stderr and not out.exists()


def test_a_checkpoint_without_a_run_config_needs_data(coarse_run, tmp_path):
    lone = tmp_path / "teacher.pt"
    lone.write_bytes((coarse_run / "teacher.pt").read_bytes())
    r = subprocess.run(
        [*rgd_exe(), "eval", "teacher", "--teacher", str(lone), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode != 0 and "pass --data" in r.stderr


def test_trace_lists_the_robot_against_the_clip_frame_by_frame(coarse_run, dataset, tmp_path):
    from train.teacher.trace import main

    out = tmp_path / "trace.json"
    main(["--teacher", str(coarse_run), "--data", str(dataset), "--clip", "squat_test",
          "--json", str(out), "--plot", str(tmp_path / "trace.png"),
          "--latency", "25"])  # fmt: skip
    blob = json.loads(out.read_text())
    clip = MotionLibrary.from_dir(dataset, "test")
    ref = clip.root_pos[: clip.length[0]]
    frames = blob["frames"]
    assert len(frames["t_s"]) == clip.length[0] and blob["latency_ms"] == [25.0, 25.0]
    assert frames["pelvis_z_ref"] == pytest.approx(ref[:, 2].tolist())
    assert frames["pelvis_z"][0] == pytest.approx(ref[0, 2], abs=1e-3)  # starts on the clip
    feet = clip.keybody_pos[: clip.length[0], [2, 5], 2]
    assert blob["lfoot_lift_ref_m"] == pytest.approx(float(np.ptp(feet[:, 0])))
    assert (tmp_path / "trace.png").stat().st_size > 0
    with pytest.raises(SystemExit, match="no clip 'nope'"):
        main(["--teacher", str(coarse_run), "--data", str(dataset), "--clip", "nope"])
    with pytest.raises(SystemExit):  # argparse: "need 0 <= MIN <= MAX", nothing run
        main(["--teacher", str(coarse_run), "--data", str(dataset), "--clip", "squat_test",
              "--latency", "30:10"])  # fmt: skip


def test_step_times_are_the_lift_offs_before_the_fall():
    from train.teacher.trace import step_times

    t = np.arange(0.0, 3.0, 0.02)

    def bump(at: float) -> np.ndarray:  # a 10 cm step of 0.3 s starting at ``at``
        return (
            0.1 * np.clip(np.sin(np.pi * (t - at) / 0.3), 0, None) * ((t >= at) & (t <= at + 0.3))
        )

    floor = np.full_like(t, 0.035)
    rows = {"t_s": t, "pelvis_z_ref": np.full_like(t, 0.79),
            "pelvis_z": np.where(t < 2.2, 0.79, 0.2),  # down at 2.2 s
            "lfoot_z_ref": floor + bump(0.5) + bump(1.5), "lfoot_z": floor + bump(1.6),
            "rfoot_z_ref": floor + bump(1.0), "rfoot_z": floor + bump(2.5)}  # fmt: skip
    s = step_times(rows)
    assert s["lfoot_steps_ref_s"] == pytest.approx([0.56, 1.56], abs=0.021)
    assert s["lfoot_steps_robot_s"] == pytest.approx([1.66], abs=0.021)
    assert s["rfoot_steps_ref_s"] == pytest.approx([1.06], abs=0.021)
    assert s["rfoot_steps_robot_s"] == []  # its only lift comes after the fall
