"""``family_teachers``: each DAgger state is labelled by the teacher of its clip's family, a
teacher whose actions would mean other targets is refused with the field, and the manifest's
held-out record follows the teacher that labels each family."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import train.student.runner as student_runner
from sim.g1_motion import MotionFileError
from tests.student.conftest import quick_student_config
from train.student.runner import StudentTrainer, run_train_student
from train.student.teachers import (
    LabelTeachers,
    TeacherMismatch,
    families_unseen_by_labellers,
    teacher_files_sha256,
)


def _other_teacher(teacher_file, path, seed: int = 1, **env):
    """``teacher_file`` with other weights (and ``env`` fields changed)."""
    from policies.config import TeacherConfig
    from policies.teacher import TeacherActorCritic

    blob = torch.load(teacher_file, weights_only=False)
    torch.manual_seed(seed)
    blob["state_dict"] = TeacherActorCritic(TeacherConfig.model_validate(blob["net"])).state_dict()
    blob["env"] = {**blob["env"], **env}
    torch.save(blob, path)
    return path


def test_each_env_gets_the_action_of_its_clips_teacher():
    from policies.config import TeacherConfig
    from policies.teacher import TeacherActorCritic

    cfg = TeacherConfig(actor_hidden=(16,), gate_hidden=(8,), critic_hidden=(8,))
    nets = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        nets.append(TeacherActorCritic(cfg).eval())
    panel = LabelTeachers(nets, np.array([0, 1, 0]))
    clip = np.array([1, 0, 2, 1, 1, 0])
    obs = np.random.default_rng(0).standard_normal((6, cfg.obs_dim)).astype(np.float32)
    got = panel.action_mean(obs, clip)
    with torch.no_grad():
        each = [n.action_mean(torch.from_numpy(obs)).double().numpy() for n in nets]
    gait = clip == 1
    np.testing.assert_allclose(got[gait], each[1][gait], atol=1e-6)
    np.testing.assert_allclose(got[~gait], each[0][~gait], atol=1e-6)
    assert not np.allclose(each[0][gait], each[1][gait])  # the two would label differently


def test_dagger_labels_a_familys_states_by_its_teacher(
    student_data, autoencoder_run, teacher_file, tmp_path
):
    gait = _other_teacher(teacher_file, tmp_path / "squat_teacher.pt")
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               family_teachers={"squat": str(gait)}, export=False)  # fmt: skip
    tr = StudentTrainer(cfg)
    try:
        env = tr.env
        env.set_fixed_starts([(c, 0) for c in range(env.lib.num_clips)])  # every clip
        env.reset()
        q, _ = tr.collector.labels()
        mine = np.array([env.lib.families[c] == "squat" for c in env.clip])
        assert mine.any() and (~mine).any()
        obs = torch.as_tensor(env.obs)
        with torch.no_grad():
            by = {k: env.teacher_targets(n.action_mean(obs).double().numpy())
                  for k, n in enumerate(tr.teachers.nets)}  # fmt: skip
        np.testing.assert_allclose(q[mine], by[1][mine], atol=1e-6)
        np.testing.assert_allclose(q[~mine], by[0][~mine], atol=1e-6)
    finally:
        tr.close()


@pytest.mark.parametrize(
    ("teachers", "error", "match"),
    [
        ({"march": "OTHER"}, MotionFileError, r"\['march'\].*family_teachers"),
        ({"squat": "RESIDUAL"}, TeacherMismatch, r"env\.residual is False.*main teacher's is True"),
        ({"squat": "MISSING"}, FileNotFoundError, r"missing\.pt"),
    ],
)
def test_a_teacher_that_cannot_label_is_refused_before_anything_is_written(
    student_data, autoencoder_run, teacher_file, tmp_path, teachers, error, match
):
    paths = {"OTHER": _other_teacher(teacher_file, tmp_path / "other.pt"),
             "RESIDUAL": _other_teacher(teacher_file, tmp_path / "abs.pt", residual=False),
             "MISSING": tmp_path / "missing.pt"}  # fmt: skip
    named = {f: str(paths[p]) for f, p in teachers.items()}
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               family_teachers=named, export=False)  # fmt: skip
    with pytest.raises(error, match=match):
        StudentTrainer(cfg)
    assert not (tmp_path / "run").exists()


def test_a_resume_refuses_a_teacher_file_that_changed(
    student_data, autoencoder_run, teacher_file, tmp_path, monkeypatch
):
    gait = _other_teacher(teacher_file, tmp_path / "squat_teacher.pt")
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               family_teachers={"squat": str(gait)}, iterations=2,
                               save_every=2, export=False)  # fmt: skip
    run_train_student(cfg)
    began = teacher_files_sha256(str(teacher_file), {"squat": str(gait)})
    blob = torch.load(tmp_path / "run" / "student.pt", weights_only=False)
    assert blob["teacher_sha256"] == began
    ckpts = sorted((tmp_path / "run" / "checkpoints").iterdir())
    more = cfg.model_copy(update={"iterations": 4})
    _other_teacher(teacher_file, gait, seed=2)  # the same path, other weights
    changed = rf"squat_teacher\.pt: changed since .*{began[str(gait)]} then"

    def no_env(*a, **kw):
        raise AssertionError("the refusal comes before the environments start")

    with monkeypatch.context() as mp:
        mp.setattr(student_runner, "TrackingEnv", no_env)
        with pytest.raises(TeacherMismatch, match=changed):
            run_train_student(more, resume=True)
        _other_teacher(teacher_file, gait, seed=1)  # back as it was: the run goes on
        other_main = _other_teacher(teacher_file, tmp_path / "main2.pt", seed=3)
        with pytest.raises(TeacherMismatch, match=r"teacher\.pt: labelled .* no longer one of its"):
            run_train_student(more.model_copy(update={"teacher": str(other_main)}), resume=True)
    assert sorted((tmp_path / "run" / "checkpoints").iterdir()) == ckpts
    assert run_train_student(more, resume=True)["iteration"] == 4


def test_held_out_record_follows_the_labelling_teacher(teacher_file, tmp_path):
    def teacher(name: str, excluded: list[str]):
        blob = torch.load(teacher_file, weights_only=False)
        blob["exclude_families"] = excluded
        torch.save(blob, tmp_path / name)
        return str(tmp_path / name)

    main = teacher("main.pt", ["squat", "wave"])
    saw = teacher("saw_squat.pt", [])
    blind = teacher("no_squat.pt", ["squat"])
    assert families_unseen_by_labellers(main, {}) == ["squat", "wave"]
    assert families_unseen_by_labellers(main, {"squat": saw}) == ["wave"]
    assert families_unseen_by_labellers(main, {"squat": blind, "wave": saw}) == ["squat"]


def test_a_teacher_given_as_a_run_folder_is_hashed_by_the_file_it_loads(teacher_file):
    """``--teacher RUN`` loads the folder's ``teacher.pt``; its hash is that file's, not an
    error on the folder."""
    from policies.manifest import sha256_file

    folder = str(teacher_file.parent)
    assert teacher_files_sha256(folder, {}) == {folder: sha256_file(teacher_file)}
