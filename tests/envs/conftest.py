from __future__ import annotations

import pytest

from tests.envs.motions import squat, standing, wave, write_dataset
from train.envs.motion_lib import MotionLibrary


@pytest.fixture(scope="session")
def dataset(tmp_path_factory):
    """A small data folder: standing, squat and wave clips (train) and a held-out squat."""
    root = tmp_path_factory.mktemp("g1data")
    return write_dataset(
        root,
        {
            "train": [standing(3.0), squat(3.0), wave(3.0)],
            "test": [squat(2.0, depth=0.4, name="squat_test")],
        },
    )


@pytest.fixture(scope="session")
def lib(dataset) -> MotionLibrary:
    return MotionLibrary.from_dir(dataset, "train")
