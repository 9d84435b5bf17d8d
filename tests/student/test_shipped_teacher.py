"""The shipped teacher, ``artifacts/teacher``: the PPO teacher a student is retrained from
without first running PPO. It loads as ``--teacher`` takes it, tracks constructed clips to
their end on rgd sim's physics (2 ms, 500 Hz PD, 18-30 ms delay), and DAgger learns its
actions."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from tests.envs.motions import squat, standing, wave, write_dataset
from tests.student.conftest import quick_student_config
from train.eval_tracking.config import EvalTeacherConfig
from train.eval_tracking.teacher import run_eval_teacher

SHIPPED = Path(__file__).resolve().parents[2] / "artifacts" / "teacher"


def test_the_shipped_teacher_tracks_a_stand_a_squat_and_a_wave_on_the_sim_physics(tmp_path):
    data = write_dataset(
        tmp_path / "data",
        {"test": [standing(3.0), squat(3.0, depth=0.4), wave(3.0)]},
    )
    res = run_eval_teacher(EvalTeacherConfig(teacher=str(SHIPPED), data=str(data)))
    assert (res["physics_dt"], res["lowlevel_hz"]) == (0.002, 500.0)
    assert res["clips"] == 3 and res["success"] == 1.0, res["families"]
    assert res["e_mpkpe"] < 0.08


def test_its_recorded_scores_are_those_of_the_network_shipped():
    best = json.loads((SHIPPED / "best.json").read_text())
    blob = torch.load(SHIPPED / "teacher.pt", weights_only=False)
    assert blob["iteration"] == best["iteration"]
    assert blob["exclude_families"] == []


def test_dagger_learns_the_shipped_teachers_actions(student_data, autoencoder_run, tmp_path):
    from train.student.runner import run_train_student

    cfg = quick_student_config(student_data, SHIPPED, autoencoder_run, tmp_path / "s",
                               export=False)  # fmt: skip
    res = run_train_student(cfg)
    assert res["status"] == "finished"
    rows = [json.loads(x) for x in (tmp_path / "s" / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["loss/probe_action_mse"] < 0.5 * rows[0]["loss/probe_action_mse_initial"]
