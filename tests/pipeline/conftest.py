"""Fixtures of the pipeline-comparison tests: untrained quick-size artifacts written by the
real export code (a latent diffusion student, an explicit-reference student and an MLP
student, same generator and decoder weights) and a small data folder of two held-out clips."""

from __future__ import annotations

import pytest

from tests.envs.motions import squat, standing, wave, write_dataset


@pytest.fixture(scope="session")
def pipe_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipedata")
    return write_dataset(
        root,
        {"train": [standing(1.0)],
         "test": [squat(1.2, depth=0.3, name="squat_test"), wave(1.0, name="wave_test")]},
    )  # fmt: skip


def _export(tmp_path_factory, student: str) -> str:
    from policies.export import export_random

    out = tmp_path_factory.mktemp("artifacts") / f"quick-{student}"
    export_random(out, seed=0, name=f"quick-{student}", preset="quick", student=student)
    return str(out)


@pytest.fixture(scope="session")
def latent_artifacts(tmp_path_factory) -> str:
    return _export(tmp_path_factory, "diffusion")


@pytest.fixture(scope="session")
def explicit_artifacts(tmp_path_factory) -> str:
    return _export(tmp_path_factory, "explicit")


@pytest.fixture(scope="session")
def mlp_artifacts(tmp_path_factory) -> str:
    return _export(tmp_path_factory, "mlp")
