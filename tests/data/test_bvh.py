"""BVH import: the parser and kinematics on hand-made files, name mapping, units, and the two
real CMU clips (the walk must walk, the hop must hop)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.human_features import bone_lengths
from train.data.bvh import (
    BVHError,
    caption_from_name,
    convert_bvh,
    import_bvh_dir,
    map_joints,
    normalize_name,
    parse_bvh,
    read_labels,
    resample,
)
from train.data.humanml3d import HumanML3DDataset, read_clip

TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
  JOINT Arm
  {
    OFFSET 1 0 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 2 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.05
0 0 0 0 0 0 0 0 0
1 0 0 0 90 0 0 0 0
2 0 0 0 90 0 0 0 90
"""


def test_parser_and_forward_kinematics():
    b = parse_bvh(TINY)
    assert b.names == ["Hips", "Arm", "Arm_end"] and b.parents == [-1, 0, 1] and b.fps == 20.0
    p = resample(b, fps=20.0)
    assert np.allclose(p[0], [[0, 0, 0], [1, 0, 0], [1, 2, 0]])
    # frame 1: root yawed 90 deg about Y (channel order X, Y, Z): the arm now points to -Z
    assert np.allclose(p[1], [[1, 0, 0], [1, 0, -1], [1, 2, -1]], atol=1e-9)
    # frame 2: root moved on, the arm turned 90 deg about its Z (after the root's Y): the end
    # site's (0, 2, 0) becomes Ry(90) Rz(90) (0, 2, 0) = (0, 0, 2)
    assert np.allclose(p[2], [[2, 0, 0], [2, 0, -1], [2, 0, 1]], atol=1e-9)


def test_resampling_halves_frames():
    b = parse_bvh(TINY.replace("Frame Time: 0.05", "Frame Time: 0.025"))
    assert len(resample(b, fps=20.0)) == 2


@pytest.mark.parametrize(
    "bad,why",
    [
        ("MOTION\nFrames: 1\n", "HIERARCHY"),
        (TINY.replace("Frames: 3", "Frames: 9"), "values for 9 frames"),
        (TINY.replace("Frame Time: 0.05", "Frame Time: 0"), "not positive"),
    ],
)
def test_bad_files_say_why(bad, why):
    with pytest.raises(BVHError, match=why):
        parse_bvh(bad)


def test_name_conventions():
    assert normalize_name("mixamorig:LeftUpLeg") == "leftupleg"
    assert normalize_name("Bip01 L Thigh") == "lthigh"
    assert caption_from_name("131_01_start_walk_stop") == "start walk stop"


@pytest.fixture
def cmu(shared_dir):
    return shared_dir / "data" / "cmu_bvh"


def test_cmu_mapping_and_bone_lengths(cmu):
    from train.data.bvh import guess_scale, read_bvh, to_hml_joints

    b = read_bvh(cmu / "131_01_start_walk_stop.bvh")
    idx, profile = map_joints(b)
    assert profile == "cmu" and len(idx) == 22
    assert b.names[idx["left_knee"]] == "LeftKnee" and b.names[idx["right_wrist"]] == "RightWrist"
    scale = guess_scale(b, idx)
    assert scale == 1.0  # the file is in metres
    bl = bone_lengths(to_hml_joints(b, idx, scale)).mean(0)
    for j, lo, hi in (
        (4, 0.3, 0.55),
        (7, 0.3, 0.55),
        (18, 0.2, 0.4),
        (20, 0.15, 0.35),
        (1, 0.05, 0.2),
    ):
        assert lo < bl[j] < hi, (j, bl[j])
    # the same file in centimetres, with Mixamo names, is recognised as such
    text = (cmu / "131_01_start_walk_stop.bvh").read_text()
    ren = {"LeftHip": "mixamorig:LeftUpLeg", "LeftKnee": "mixamorig:LeftLeg"}
    for a, c in ren.items():
        text = text.replace(f"JOINT {a}\n", f"JOINT {c}\n")
    b2 = parse_bvh(text)
    b2.offsets *= 100
    b2.motion[:, :3] *= 100
    idx2, _ = map_joints(b2, {"left_hip": "mixamorig:LeftUpLeg", "left_knee": "mixamorig:LeftLeg"})
    assert guess_scale(b2, idx2) == 0.01


def _contact_runs(c: np.ndarray) -> int:
    """Number of separate runs of contact."""
    return int(((c[1:] > 0.5) & (c[:-1] <= 0.5)).sum() + (c[0] > 0.5))


def test_cmu_walk_walks_and_hop_hops(cmu, tmp_path):
    rep = import_bvh_dir(cmu, tmp_path)
    assert not rep.rejected and len(rep.imported) == 2
    walk = read_clip(tmp_path, "131_01_start_walk_stop")
    j, f = walk.joints, walk.features
    assert np.linalg.norm(j[-1, 0, [0, 2]] - j[0, 0, [0, 2]]) > 1.5  # it travels
    assert j[..., 1].min() == pytest.approx(0.0, abs=1e-5)  # on the floor
    left, right = f[:, 259:261].max(1), f[:, 261:263].max(1)
    assert _contact_runs(left) >= 3 and _contact_runs(right) >= 3  # steps with both feet...
    assert ((left > 0.5) & (right < 0.5)).sum() > 10 and (
        (right > 0.5) & (left < 0.5)
    ).sum() > 10  # ...in turn
    assert walk.captions[0].text == "start walk stop"
    hop = read_clip(tmp_path, "131_03_start_hop_stop")
    j = hop.joints
    feet_h = j[:, [7, 8, 10, 11], 1].min(1)
    assert (feet_h > 0.05).sum() >= 2  # both feet off the ground
    one_up = (j[:, [7, 10], 1].min(1) > 0.08) ^ (j[:, [8, 11], 1].min(1) > 0.08)
    assert one_up.sum() > 10  # one foot up while the other stands
    pelvis = j[:, 0, 1]
    assert pelvis.max() - np.median(pelvis) > 0.1  # vertical root motion
    # facing +Z at the start: left hip at +x
    assert j[0, 1, 0] > j[0, 2, 0]
    assert len(HumanML3DDataset(tmp_path, "all")) == 2
    # resuming keeps finished clips
    assert import_bvh_dir(cmu, tmp_path).skipped == [
        "131_01_start_walk_stop",
        "131_03_start_hop_stop",
    ]


def test_labels_and_mapping_files(cmu, tmp_path):
    (tmp_path / "labels.csv").write_text(
        "file,caption\n131_01_start_walk_stop.bvh,a person walks forward and stops\n"
        "131_01_start_walk_stop,someone starts walking then stops\n"
    )
    assert read_labels(tmp_path / "labels.csv") == {
        "131_01_start_walk_stop": [
            "a person walks forward and stops",
            "someone starts walking then stops",
        ]
    }
    (tmp_path / "labels.json").write_text(
        json.dumps({"131_03_start_hop_stop.bvh": ["a person hops"]})
    )
    src = tmp_path / "src"
    src.mkdir()
    (src / "131_03_start_hop_stop.bvh").write_text((cmu / "131_03_start_hop_stop.bvh").read_text())
    (src / "broken.bvh").write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n"
    )
    (tmp_path / "map.json").write_text(json.dumps({"head": "Head", "neck": "Neck"}))
    rep = import_bvh_dir(
        src, tmp_path / "out", labels=tmp_path / "labels.json", mapping=tmp_path / "map.json"
    )
    assert [r["file"].endswith("broken.bvh") for r in rep.rejected] == [True]
    assert "'Head', which the file does not have" in rep.rejected[0]["reason"]
    assert read_clip(tmp_path / "out", "131_03_start_hop_stop").captions[0].text == "a person hops"
    with pytest.raises(BVHError, match="unknown HumanML3D joint"):
        convert_bvh(src / "131_03_start_hop_stop.bvh", {"tail": "Hips"})
    with pytest.raises(BVHError, match="no head or ankle joint"):
        convert_bvh(src / "broken.bvh")
