"""Fixtures of the tracking-evaluation tests: a small data folder with two held-out clips of
two families and untrained quick-size artifacts written by the real export code."""

from __future__ import annotations

import pytest

from tests.envs.motions import squat, standing, wave, write_dataset


@pytest.fixture(scope="session")
def eval_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaldata")
    return write_dataset(
        root,
        {"train": [standing(1.0)],
         "test": [squat(1.2, depth=0.3, name="squat_test"), wave(1.0, name="wave_test")]},
    )  # fmt: skip


@pytest.fixture(scope="session")
def quick_artifacts(tmp_path_factory) -> str:
    from policies.export import export_random

    out = tmp_path_factory.mktemp("artifacts") / "random-quick"
    export_random(out, seed=0, name="random-quick", preset="quick")
    return str(out)
