from __future__ import annotations

import pytest

import train.teacher.config  # noqa: F401  (registers the presets)
from rgd.config import preset
from tests.envs.motions import squat, standing, wave, write_dataset
from train.teacher.config import TeacherTrainConfig


@pytest.fixture(scope="session")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("teacherdata")
    return write_dataset(
        root,
        {"train": [standing(2.0), squat(2.0), wave(2.0)],
         "val": [squat(1.5, depth=0.35, name="squat_val")],
         "test": [squat(1.5, depth=0.4, name="squat_test")]},
    )  # fmt: skip


def quick_config(data, out, **kw) -> TeacherTrainConfig:
    base = preset("train.teacher", "quick")
    return TeacherTrainConfig.model_validate(
        {**base.model_dump(), "data": str(data), "out": str(out), **kw}
    )
