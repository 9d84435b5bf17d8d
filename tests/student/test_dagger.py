"""DAgger: the quick preset learns the teacher (seeded), every student kind runs through the
same loop, --resume continues exactly, and NaN stops training at the step and env."""

from __future__ import annotations

import json

import pytest
import torch

from tests.student.conftest import quick_student_config
from train.student.runner import TrainingStopped, run_train_student
from train.teacher import checkpoint as ck


def _rows(run) -> list[dict]:
    return [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]


def test_quick_preset_reduces_imitation_loss(student_data, autoencoder_run, teacher_file,
                                             tmp_path):  # fmt: skip
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               export=False)  # fmt: skip
    res = run_train_student(cfg)
    assert res["status"] == "finished" and res["iteration"] == cfg.iterations
    rows = _rows(tmp_path / "run")
    assert [r["iteration"] for r in rows] == list(range(1, cfg.iterations + 1))
    first, last = rows[0], rows[-1]
    # the fixed probe set (states of the first rollout): untrained vs trained student
    assert last["loss/probe_action_mse"] < 0.2 * first["loss/probe_action_mse_initial"]
    assert last["loss/probe"] < 0.2 * first["loss/probe_initial"]
    assert last["loss/train"] < first["loss/train"]
    # beta annealed to 0: the student drives at the end, and still imitates on its own states
    assert first["rollout/teacher_share"] == 1.0 and last["rollout/teacher_share"] == 0.0
    assert last["rollout/action_mse"] < first["loss/probe_action_mse_initial"]
    assert last["buffer/size"] == cfg.iterations * cfg.dagger.steps_per_env * cfg.num_envs
    assert last["perf/env_steps_per_s"] > 0
    assert (tmp_path / "run" / "student.pt").is_file()
    assert list((tmp_path / "run" / "tb").iterdir())


@pytest.mark.parametrize("kind", ["mlp", "explicit"])
def test_baselines_through_the_same_loop(kind, student_data, autoencoder_run, teacher_file,
                                         tmp_path):  # fmt: skip
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / kind,
                               iterations=3, export=False, net={"kind": kind, "width": 64,
                               "depth": 2, "cond_width": 64, "freq_dim": 32})  # fmt: skip
    run_train_student(cfg)
    rows = _rows(tmp_path / kind)
    assert rows[-1]["loss/probe_action_mse"] < 0.5 * rows[0]["loss/probe_action_mse_initial"]
    blob = torch.load(tmp_path / kind / "student.pt", weights_only=False)
    assert blob["net"]["kind"] == kind
    assert blob["latent_sources"] == (["reference"] if kind == "explicit" else ["encode"])


@pytest.mark.parametrize("net", [None, {"action_horizon": 3, "ensemble_decay": 0.5}])
def test_resume_continues_exactly(net, student_data, autoencoder_run, teacher_file, tmp_path):
    # with chunks, the samples still waiting for labels and the held chunks resume too
    kw = {"export": False, "save_every": 2, **({"net": net} if net else {})}
    full = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "a",
                                iterations=4, **kw)  # fmt: skip
    run_train_student(full)
    part = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "b",
                                iterations=2, **kw)  # fmt: skip
    run_train_student(part)
    res = run_train_student(part.model_copy(update={"iterations": 4}), resume=True)
    assert res["iteration"] == 4
    assert res["first"]["iteration"] == 1  # progress is still told against the untrained one
    assert res["first"]["loss/probe_action_mse_initial"] > 0.0
    a = torch.load(tmp_path / "a" / "student.pt", weights_only=False)["state_dict"]
    b = torch.load(tmp_path / "b" / "student.pt", weights_only=False)["state_dict"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert [r["iteration"] for r in _rows(tmp_path / "b")] == [1, 2, 3, 4]
    assert _rows(tmp_path / "a")[-1]["buffer/size"] == _rows(tmp_path / "b")[-1]["buffer/size"]
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        run_train_student(part.model_copy(update={"out": str(tmp_path / "c")}), resume=True)


def test_nan_stops_with_step_and_env_keeping_last_checkpoint(
    student_data, autoencoder_run, teacher_file, tmp_path, monkeypatch
):
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               iterations=2, save_every=2, export=False)  # fmt: skip
    run_train_student(cfg)
    ckpt = tmp_path / "run" / "checkpoints"
    good = sorted(ckpt.glob("ckpt_*.pt"))
    final = (tmp_path / "run" / "student.pt").stat().st_mtime_ns
    load = ck.load_teacher

    def nan_teacher(path):  # the same file (a resume checks it), a NaN weight once loaded
        net, env = load(path)
        w = next(p for n, p in net.named_parameters() if n.endswith("weight"))
        w.data.fill_(float("nan"))
        return net, env

    monkeypatch.setattr(ck, "load_teacher", nan_teacher)
    more = cfg.model_copy(update={"iterations": 4})
    with pytest.raises(TrainingStopped) as e:
        run_train_student(more, resume=True)
    msg = str(e.value)
    assert "non-finite teacher action at iteration 2, rollout step 0, environment 0" in msg
    assert "ckpt_000002.pt" in msg
    assert sorted(ckpt.glob("ckpt_*.pt")) == good
    assert json.loads((ckpt / "latest.json").read_text())["iteration"] == 2
    assert (tmp_path / "run" / "student.pt").stat().st_mtime_ns == final  # not overwritten


def test_family_weights_must_name_the_students_families(
    student_data, autoencoder_run, teacher_file, tmp_path
):
    from sim.g1_motion import MotionFileError

    blob = torch.load(teacher_file, weights_only=False)
    blob["env"]["clip_family_weights"] = {"walk_forward": 4.0}  # a family this data lacks
    weighted = tmp_path / "weighted_teacher.pt"
    torch.save(blob, weighted)
    cfg = quick_student_config(student_data, weighted, autoencoder_run, tmp_path / "run",
                               iterations=1, export=False)  # fmt: skip
    with pytest.raises(MotionFileError, match=r"walk_forward.*clip_family_weights.*teacher's"):
        run_train_student(cfg)
    with pytest.raises(MotionFileError, match=r"\['march'\]") as e:  # the student's own
        run_train_student(cfg.model_copy(update={"clip_family_weights": {"march": 2.0}}))
    assert "teacher's" not in str(e.value)
    assert not (tmp_path / "run").exists()  # refused before anything was written
    run_train_student(cfg.model_copy(update={"clip_family_weights": {"squat": 2.0}}))
    env = json.loads((tmp_path / "run" / "env.json").read_text())
    assert env["clip_family_weights"] == {"squat": 2.0}
    assert env["termination"]["schedule"] == "fixed"  # the student's env, not the teacher's


@pytest.mark.parametrize("decay", [None, 0.5])
def test_an_action_chunk_student_learns_through_the_same_loop(decay, student_data,
                                                               autoencoder_run, teacher_file,
                                                               tmp_path):  # fmt: skip
    from train.student.runner import StudentTrainer

    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "c",
                               iterations=4, export=False,
                               net={"action_horizon": 3, "ensemble_decay": decay, "width": 64,
                                    "depth": 2, "cond_width": 64, "freq_dim": 32})  # fmt: skip
    run_train_student(cfg)
    rows = _rows(tmp_path / "c")
    assert rows[-1]["loss/probe_action_mse"] < 0.5 * rows[0]["loss/probe_action_mse_initial"]
    # the last two steps' samples wait for their next labels
    n = cfg.num_envs
    assert rows[-1]["buffer/size"] == cfg.iterations * cfg.dagger.steps_per_env * n - 2 * n
    tr = StudentTrainer(cfg.model_copy(update={"out": str(tmp_path / "d")}))
    tr.iterate()
    assert tr.buffer.label.shape[1] == 69
    assert (tr.collector.ensemble is None) == (decay is None)  # rollouts act as serve will
    tr.close()
