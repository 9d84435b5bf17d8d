"""The MotionMillion layout (272 values, 30 fps) trains through the same commands."""

from __future__ import annotations

import numpy as np
import pytest

from tests.train_language.conftest import small
from train.data.humanml3d import FeatureStats
from train.data.motionmillion import (
    MM_GROUPS,
    joints_to_mm272,
    resample_joints,
    write_mm_clip,
    write_mm_split,
    write_mm_stats,
)
from train.language.autoencoder import run_train_autoencoder
from train.language.data import load_data
from train.language.evaluator import run_train_evaluator


@pytest.fixture(scope="module")
def mm_data(tiny_data, tmp_path_factory):
    """The tiny library's joints, resampled to 30 fps, written in MotionMillion layout."""
    src = load_data(tiny_data)
    root = tmp_path_factory.mktemp("mm")
    stats = FeatureStats(272)
    for split in ("train", "val", "test"):
        names = []
        for c in src.split(split):
            joints = np.load(tiny_data / "new_joints" / f"{c.name}.npy")
            vec = joints_to_mm272(resample_joints(joints, 20.0, 30.0))
            write_mm_clip(root, c.name, vec, c.captions)
            stats.add(vec)
            names.append(c.name)
        write_mm_split(root, split, names)
    write_mm_stats(root, *stats.finish(MM_GROUPS))
    return root


def test_autoencoder_and_evaluator_on_motionmillion(mm_data, tmp_path):
    d = load_data(mm_data)
    assert d.format == "motionmillion" and d.feature_dim == 272 and d.fps == 30.0
    kw = {"steps": 3, "batch_size": 4}
    ae = run_train_autoencoder(small("train.autoencoder", tmp_path / "ae", mm_data, **kw,
                                     window_frames=32))  # fmt: skip
    assert ae["status"] == "done" and ae["val"] == {}
    ev = run_train_evaluator(small("train.evaluator", tmp_path / "ev", mm_data, **kw,
                                   val_every=3))  # fmt: skip
    assert ev["status"] == "done" and 0.0 <= ev["val"]["val/r_precision_top3"] <= 1.0
