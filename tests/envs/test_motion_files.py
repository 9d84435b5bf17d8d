"""Reference motions: a malformed file, or one violating joint limits, is rejected by name."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from sim.g1_facts import G1, JOINT_ORDER
from sim.g1_motion import MotionFileError
from tests.conftest import rgd_exe
from tests.envs.motions import standing, write_dataset
from train.envs.motion_lib import MotionLibrary


def test_malformed_file_is_rejected_with_its_name(tmp_path):
    root = write_dataset(tmp_path, {"train": [standing(1.0)]})
    bad = root / "g1" / "broken.npz"
    bad.write_bytes(b"this is not an npz file")
    with pytest.raises(MotionFileError, match="broken.npz"):
        MotionLibrary.from_dir(root)


def test_joint_limit_violation_is_rejected_with_its_name(tmp_path):
    m = standing(1.0, name="overbent")
    root = write_dataset(tmp_path, {"train": [standing(1.0)]})
    knee = JOINT_ORDER.index("left_knee_joint")
    m.joint_pos[10:, knee] = G1.q_upper[knee] + 0.3
    # written around the validating save, as a buggy tool would
    info = {"name": "overbent", "joint_order": list(G1.joint_names),
            "keybodies": list(G1.keybodies)}  # fmt: skip
    arrays = ("root_pos", "root_quat", "joint_pos", "joint_vel", "keybody_pos", "foot_contact")
    np.savez(
        root / "g1" / "overbent.npz",
        **{k: getattr(m, k) for k in arrays},
        fps=np.float64(50.0),
        info=np.array(json.dumps(info)),
    )
    with pytest.raises(MotionFileError, match=r"overbent\.npz.*left_knee_joint"):
        MotionLibrary.from_dir(root)


def test_split_listing_a_missing_file(tmp_path):
    root = write_dataset(tmp_path, {"train": [standing(1.0)]})
    (root / "g1" / "train.txt").write_text("stand\nghost\n")
    with pytest.raises(MotionFileError, match="ghost"):
        MotionLibrary.from_dir(root, "train")


def test_cli_names_the_bad_file(tmp_path):
    root = write_dataset(tmp_path / "d", {"train": [standing(1.0)]})
    (root / "g1" / "stand.npz").write_bytes(b"\x00garbage")
    r = subprocess.run(
        [*rgd_exe(), "train", "teacher", "--data", str(root), "--preset", "quick",
         "--out", str(tmp_path / "run"), "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2
    assert "stand.npz" in r.stderr


def test_family_from_metadata_from_the_name_or_unknown():
    from dataclasses import replace

    from train.envs.motion_lib import motion_family

    m = standing(0.5, name="walk_forward_00003")
    assert motion_family(m) == "walk_forward_00003"  # meta.family (the helper sets it)
    assert motion_family(replace(m, meta={})) == "walk_forward"
    assert motion_family(replace(m, name="012314", meta={"family": None})) == "?"
