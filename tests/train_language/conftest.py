"""Fixtures of the language-training tests: a tiny rgd-synth library (6 families, 36 clips,
built once per session in a second or two) and one torch thread (the machine is shared)."""

from __future__ import annotations

import warnings

import pytest
import torch

FAMILIES = ("wave_right", "jump_in_place", "walk_forward", "squat", "backflip", "clap")


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="torch")
        warnings.filterwarnings("ignore", message=".*requires_grad.*", category=UserWarning)
        yield


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """HumanML3D-layout rgd-synth: 6 families x 3 clips, mirrored; 12 train/val/test clips."""
    from train.data.synth import build_library
    from train.data.synth.config import SynthConfig

    root = tmp_path_factory.mktemp("tinydata") / "humanml3d"
    build_library(root, SynthConfig(clips_per_family=3, families=FAMILIES, workers=1))
    return root


def small(kind: str, out, data, **kw):
    """A quick preset shrunk to a few steps (tests only; the presets stay as they are)."""
    import train.language.config  # noqa: F401
    from rgd.config import preset

    base = {"out": str(out), "data": str(data), "log_every": 1, "val_every": 0,
            "checkpoint_every": 1000, "warmup_steps": 1}  # fmt: skip
    return preset(kind, "quick", **{**base, **kw})
