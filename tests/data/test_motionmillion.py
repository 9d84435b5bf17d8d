"""The MotionMillion 272 layout: joints round trip, files, loader, import into HumanML3D."""

from __future__ import annotations

import numpy as np
import pytest

from train.data.humanml3d import HumanML3DDataset, read_clip
from train.data.motionmillion import (
    MM_DIM,
    MOTION_DIR,
    MotionMillionDataset,
    import_motionmillion,
    joints_to_mm272,
    mm272_to_joints,
    resample_joints,
    write_mm_clip,
    write_mm_split,
)


@pytest.fixture
def joints(shared_dir):
    return np.load(shared_dir / "data" / "humanml3d_example" / "new_joints" / "012314.npy").astype(
        np.float64
    )


def test_positions_round_trip(joints):
    vec = joints_to_mm272(joints)
    assert vec.shape == (170, MM_DIM)
    assert np.abs(mm272_to_joints(vec) - joints).max() < 1e-5
    six = vec[:, 140:].reshape(170, 22, 6)
    assert np.allclose(np.linalg.norm(six[..., :3], axis=-1), 1.0, atol=1e-5)
    assert np.allclose(vec[0, 2:8], [1, 0, 0, 0, 1, 0])  # no heading change on the first row


def test_files_loader_and_import(tmp_path, joints):
    mm = tmp_path / "mm"
    vec = joints_to_mm272(resample_joints(joints, 20.0, 30.0))
    write_mm_clip(mm, "set_a/serve", vec, ["a person serves a ball"])
    write_mm_clip(mm, "nan", np.full((100, MM_DIM), np.nan), ["broken"])
    write_mm_clip(mm, "narrow", np.zeros((100, 263)), ["wrong size"])
    write_mm_split(mm, "all", ["set_a/serve", "nan", "narrow"])
    ds = MotionMillionDataset(mm, "all")
    assert [it.name for it in ds] == ["set_a/serve"]
    why = {r.name: r.reason for r in ds.rejected}
    assert "NaN" in why["nan"] and "wrong feature size 263" in why["narrow"]
    rep = import_motionmillion(mm, tmp_path / "h3d")
    assert rep.imported == ["set_a_serve"] and len(rep.rejected) == 2
    c = read_clip(tmp_path / "h3d", "set_a_serve")
    assert c.features.shape[1] == 263 and abs(len(c.features) - 169) <= 1
    assert np.abs(c.joints[0] - joints[0]).max() < 0.02  # same pose, resampled 20 -> 30 -> 20 fps
    assert len(HumanML3DDataset(tmp_path / "h3d", "all")) == 1
    assert (mm / MOTION_DIR / "set_a" / "serve.npy").is_file()
