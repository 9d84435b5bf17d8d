"""rgd-synth: families, physical plausibility, captions that match the motion, determinism,
splits by parameter group, resumable builds."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from rgd.config import preset
from train.data.humanml3d import HumanML3DDataset, read_clip, read_meta, read_split
from train.data.synth import FAMILIES, SynthConfig, build_library
from train.data.synth.captions import mirror_text
from train.data.synth.families import generate
from train.data.synth.library import plan

ISSUE_FAMILIES = {
    "walk_forward",
    "walk_backward",
    "walk_circle",
    "run",
    "march",
    "sidestep",
    "turn_in_place",
    "wave_left",
    "wave_right",
    "wave_both",
    "raise_one_arm",
    "raise_both_arms",
    "reach_forward",
    "clap",
    "punch",
    "kick",
    "squat",
    "lunge",
    "bow",
    "jump_in_place",
    "jump_forward",
    "hop_one_foot",
    "spin",
    "jumping_jacks",
    "stretch",
    "look_around",
    "crouch",
    "dance_sway",
    "arm_circles",
    "salute",
    "kung_fu",
    "backflip",
    "transition",
}


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Every family, three clips each (plus mirrors), built in-process."""
    out = tmp_path_factory.mktemp("synth")
    cfg = SynthConfig(clips_per_family=3, workers=1, seed=3)
    return out, cfg, build_library(out, cfg)


def test_families_cover_the_issue():
    assert set(FAMILIES) >= ISSUE_FAMILIES and len(FAMILIES) >= 30


def test_presets():
    assert len(plan(preset("synth", "default"), "/x")) * 2 >= 10_000
    assert 200 <= len(plan(preset("synth", "quick"), "/x")) * 2 <= 1000


def test_library_is_physically_plausible(library):
    out, cfg, rep = library
    assert not rep.rejected
    assert rep.clips == 2 * 3 * len(FAMILIES)
    assert rep.slide_cm < 0.01 and rep.slide_max_cm < 0.05  # cm per contact frame
    assert rep.min_height_m > -0.002  # no joint under the floor
    assert rep.max_bone_err_m < 1e-4
    assert rep.max_knee_deg < 160 and rep.max_hyperextension_m < 0.01
    for name in read_split(out, "all"):
        c = read_clip(out, name)
        assert 2.0 <= len(c.features) / 20.0 <= 10.0, name
        assert len(c.captions) >= cfg.captions_per_clip and len(
            {x.text for x in c.captions}
        ) == len(c.captions)
        assert c.features[:, -4:].any(), f"{name}: no foot ever in contact"


def test_splits_are_disjoint_parameter_groups(library):
    out, _, rep = library
    splits = {s: set(read_split(out, s)) for s in ("train", "val", "test")}
    assert (
        all(splits.values())
        and not (splits["train"] & splits["test"])
        and not (splits["train"] & splits["val"])
    )
    groups = {
        s: {(read_meta(out, n)["source_family"], read_meta(out, n)["group"]) for n in v}
        for s, v in splits.items()
    }
    assert not (groups["train"] & groups["test"])
    for n in splits["test"]:  # a clip and its mirror stay together
        twin = n[1:] if n.startswith("M") else "M" + n
        assert twin in splits["test"]
    assert (out / "Mean.npy").is_file() and len(HumanML3DDataset(out, "train")) == rep.splits[
        "train"
    ]


def test_mirrored_clip_has_mirrored_captions_and_motion(library):
    out, _, _ = library
    a, m = read_clip(out, "wave_right_00000"), read_clip(out, "Mwave_right_00000")
    assert [mirror_text(c.text) for c in a.captions] == [c.text for c in m.captions]
    assert all("right" in c.text for c in a.captions) and all("left" in c.text for c in m.captions)
    assert read_meta(out, "Mwave_right_00000")["family"] == "wave_left"
    assert (
        np.abs(a.joints[:, 21] - m.joints[:, 20] * [-1, 1, 1]).max() < 0.02
    )  # right wrist <-> left wrist


def _travel(j, k):
    return float(np.linalg.norm(np.diff(j[:, k], axis=0), axis=-1).sum())


@pytest.mark.parametrize(
    "family,moving,still",
    [
        ("wave_right", 21, 20),
        ("wave_left", 20, 21),
        ("kick", None, None),
        ("hop_one_foot", None, None),
        ("salute", None, None),
    ],
)
def test_captions_name_the_side_that_moves(family, moving, still):
    rng = np.random.default_rng(0)
    fam = FAMILIES[family]
    for _ in range(4):
        p = fam.sample(rng, rng.random())
        g = generate(fam, p, rng, 4)
        side = p["side"]
        if family == "kick" or family == "salute":
            moving, still = (
                ({"left": 10, "right": 11}[side], {"left": 11, "right": 10}[side])
                if family == "kick"
                else ({"left": 20, "right": 21}[side], {"left": 21, "right": 20}[side])
            )
        if family == "hop_one_foot":  # the hopping foot lands again and again; the other stays up
            stance = {"left": (0, 1), "right": (2, 3)}[side]
            other = {"left": (2, 3), "right": (0, 1)}[side]
            assert g.contacts[:, stance].sum() > 2 * g.contacts[:, other].sum() * 0.5
        else:
            assert _travel(g.joints, moving) > 2 * _travel(g.joints, still)
        assert all(side in c for c in g.captions), g.captions
        other_side = {"left": "right", "right": "left"}[side]
        assert not any(
            f" {other_side} hand" in c or f"{other_side} leg" in c
            for c in g.captions
            if family != "hop_one_foot"
        )


def test_walks_travel_and_turns_turn():
    rng = np.random.default_rng(1)
    g = generate(FAMILIES["walk_forward"], FAMILIES["walk_forward"].sample(rng, 0.5), rng)
    assert g.joints[-1, 0, 2] - g.joints[0, 0, 2] > 1.0
    p = FAMILIES["turn_in_place"].sample(rng, 0.9)
    p["side"] = "left"
    g = generate(FAMILIES["turn_in_place"], p, rng)
    fwd = g.joints[-1, 1] - g.joints[-1, 2]  # across the hips, pointing left
    yaw = np.arctan2(-fwd[2], fwd[0])  # heading change of the body (left turn: positive)
    assert yaw > p["angle"] * 0.8 or yaw < -np.pi + 0.3
    assert np.linalg.norm(g.joints[-1, 0, [0, 2]] - g.joints[0, 0, [0, 2]]) < 0.3


def _digest(root):
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name not in ("synth_report.json", "synth_config.json"):
            h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()


def test_deterministic_per_seed_and_resumable(tmp_path):
    fams = ("wave_right", "jump_forward", "walk_circle")
    cfg = SynthConfig(clips_per_family=3, families=fams, workers=1, seed=5)
    a, b = tmp_path / "a", tmp_path / "b"
    build_library(a, cfg)
    progress = []
    rep = build_library(
        b,
        cfg.model_copy(update={"workers": 2}),
        progress=lambda d, n, name: progress.append((d, n)),
    )
    assert _digest(a) == _digest(b)  # worker count and order don't matter
    assert progress[-1] == (9, 9) and rep.written == 18
    c = tmp_path / "c"
    build_library(c, cfg.model_copy(update={"seed": 6}))
    assert _digest(a) != _digest(c)
    # an interrupted build: one clip lost a file, a stray temp file is left
    (a / "texts" / "jump_forward_00001.txt").unlink()
    (a / "new_joint_vecs" / ".x.npy.123.tmp").write_bytes(b"half")
    rep = build_library(a, cfg)
    assert rep.written == 2 and rep.skipped == 16  # the clip and its mirror are made together
    (a / "new_joint_vecs" / ".x.npy.123.tmp").unlink()
    assert _digest(a) == _digest(b)
    with pytest.raises(ValueError, match="another config"):
        build_library(a, cfg.model_copy(update={"seed": 9}))


def test_config_validation():
    with pytest.raises(ValueError, match="unknown families"):
        SynthConfig(families=("moonwalk",))
    with pytest.raises(ValueError):
        SynthConfig(captions_per_clip=2)


@pytest.mark.slow
def test_quick_preset_builds_fast(tmp_path):
    import time

    t = time.monotonic()
    rep = build_library(tmp_path, preset("synth", "quick"))
    assert rep.clips == 330 and not rep.rejected and time.monotonic() - t < 60
