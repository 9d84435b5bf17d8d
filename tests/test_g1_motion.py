"""The G1 reference-motion file: round trip, validation, atomic writes."""

from __future__ import annotations

import numpy as np
import pytest

from sim.g1_facts import G1
from sim.g1_motion import G1Motion, MotionFileError


def motion(t: int = 20) -> G1Motion:
    return G1Motion(
        root_pos=np.tile([0.0, 0.0, 0.79], (t, 1)),
        root_quat=np.tile([1.0, 0.0, 0.0, 0.0], (t, 1)),
        joint_pos=np.tile(G1.home_q, (t, 1)),
        joint_vel=np.zeros((t, 23)),
        keybody_pos=np.zeros((t, 12, 3)),
        foot_contact=np.ones((t, 2), dtype=bool),
        name="stand",
        captions=["stand still"],
    )


def test_roundtrip(tmp_path):
    m = motion()
    p = m.save(tmp_path / "stand.npz")
    back = G1Motion.load(p)
    np.testing.assert_allclose(back.joint_pos, m.joint_pos, atol=1e-6)
    assert back.captions == ["stand still"] and back.fps == 50.0
    assert not list(tmp_path.glob("*.tmp*"))


def test_limits_nan_and_shape_rejected_with_name(tmp_path):
    m = motion()
    m.joint_pos[3, 3] = 3.5
    with pytest.raises(MotionFileError, match="left_knee_joint"):
        m.save(tmp_path / "bad.npz")
    m = motion()
    m.root_pos[0, 0] = np.nan
    with pytest.raises(MotionFileError, match="NaN"):
        m.validate("clip_7")
    m = motion()
    m.keybody_pos = np.zeros((20, 11, 3))
    with pytest.raises(MotionFileError, match="keybody_pos"):
        m.validate()


def test_garbage_file_rejected(tmp_path):
    p = tmp_path / "junk.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(MotionFileError, match="junk.npz"):
        G1Motion.load(p)


def test_interrupted_save_leaves_nothing_that_looks_complete(tmp_path, monkeypatch):
    m = motion()
    m.save(tmp_path / "old.npz")

    def boom(self, fh):
        fh.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt

    monkeypatch.setattr(G1Motion, "_write", boom)
    with pytest.raises(KeyboardInterrupt):
        m.save(tmp_path / "new.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.npz"]
    G1Motion.load(tmp_path / "old.npz")


def test_meta_and_contacts_roundtrip(tmp_path):
    m = motion()
    m.foot_contact[::2, 0] = False
    m.meta = {"setting": "fast", "scale": {"leg": 0.76}, "source": {"clip": "x"}}
    back = G1Motion.load(m.save(tmp_path / "m.npz"))
    assert back.meta == m.meta
    np.testing.assert_array_equal(back.foot_contact, m.foot_contact)
    assert back.duration_s == pytest.approx(20 / 50.0)
