"""The HumanML3D layout: writing and reading clips, captions, splits, stats, and the loader's
rejections of bad input (each with the file and the reason)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.human_features import features_to_joints
from train.data.humanml3d import (
    Caption,
    FeatureStats,
    HumanML3DDataset,
    clip_complete,
    parse_text_line,
    pos_tokens,
    read_clip,
    read_texts,
    write_clip,
    write_mean_std,
    write_split,
)


@pytest.fixture
def example_feats(shared_dir):
    return np.load(shared_dir / "data" / "humanml3d_example" / "new_joint_vecs" / "012314.npy")


def test_write_read_round_trip(tmp_path, example_feats):
    caps = [
        "a person serves a tennis ball",
        Caption("someone swings the right arm overhead", start=1.0, end=5.5),
    ]
    write_clip(tmp_path, "012314", example_feats, caps, meta={"family": "tennis"})
    c = read_clip(tmp_path, "012314")
    assert np.array_equal(c.features, example_feats)
    assert np.abs(c.joints - features_to_joints(example_feats)).max() == 0.0
    assert [x.text for x in c.captions] == [caps[0], caps[1].text]
    assert c.captions[1].start == 1.0 and c.captions[1].end == 5.5
    assert c.captions[0].tokens[:3] == ("a/DET", "person/NOUN", "serve/VERB")
    assert c.family == "tennis"
    assert clip_complete(tmp_path, "012314", meta=True)
    assert not [p for p in tmp_path.rglob("*") if ".tmp" in p.name]


def test_text_lines_lenient():
    c = parse_text_line("a man walks forward#a/DET man/NOUN walk/VERB forward/ADV#nan#nan")
    assert c.text == "a man walks forward" and c.whole
    assert parse_text_line("just a caption").tokens == ()
    assert parse_text_line("   #x#0#0") is None
    assert pos_tokens("A woman waves her left hand twice") == [
        "a/DET",
        "woman/NOUN",
        "wave/VERB",
        "her/DET",
        "left/ADJ",
        "hand/NOUN",
        "twice/ADV",
    ]


def test_incomplete_clip_is_not_complete(tmp_path, example_feats):
    write_clip(tmp_path, "a", example_feats, ["x y"])
    (tmp_path / "texts" / "a.txt").unlink()
    assert not clip_complete(tmp_path, "a")


def _library(tmp_path, feats):
    write_clip(
        tmp_path,
        "good",
        feats,
        ["a person serves", Caption("the serve itself", start=2.0, end=6.0)],
        meta={"family": "tennis"},
    )
    write_clip(tmp_path, "short", feats[:10], ["too short"])
    nan = feats.copy()
    nan[5, 7] = np.nan
    (tmp_path / "new_joint_vecs").mkdir(exist_ok=True)
    np.save(tmp_path / "new_joint_vecs" / "nan.npy", nan)
    np.save(tmp_path / "new_joint_vecs" / "wide.npy", np.zeros((80, 272), np.float32))
    np.save(tmp_path / "new_joint_vecs" / "cube.npy", np.zeros((80, 22, 3), np.float32))
    (tmp_path / "new_joint_vecs" / "junk.npy").write_bytes(b"this is not numpy")
    np.save(tmp_path / "new_joint_vecs" / "mute.npy", feats)
    for n in ("nan", "wide", "cube", "junk"):
        (tmp_path / "texts" / f"{n}.txt").write_text("a caption#a/DET caption/NOUN#0.0#0.0\n")
    write_split(
        tmp_path, "train", ["good", "short", "nan", "wide", "cube", "junk", "mute", "absent"]
    )


def test_dataset_rejects_bad_clips_and_goes_on(tmp_path, example_feats):
    _library(tmp_path, example_feats)
    ds = HumanML3DDataset(tmp_path, "train")
    names = [it.name for it in ds]
    assert names == ["good", "good@2-6"]
    assert ds[0].features.dtype == np.float32 and ds[0].features.shape == (170, 263)
    assert ds[0].captions == ["a person serves"] and ds[0].family == "tennis"
    assert len(ds[1].features) == 80
    why = {r.name: r.reason for r in ds.rejected}
    assert "fewer than the minimum 40" in why["short"]
    assert "NaN" in why["nan"]
    assert "wrong feature size 272" in why["wide"]
    assert "unknown format" in why["cube"] and "unknown format" in why["junk"]
    assert why["mute"].startswith("no captions") or "captions" in why["mute"]
    assert "missing" in why["absent"]
    assert all(r.path.endswith((".npy", ".txt")) for r in ds.rejected)


def test_dataset_normalizes_with_mean_std(tmp_path, example_feats):
    write_clip(tmp_path, "good", example_feats, ["a person serves"])
    write_split(tmp_path, "test", ["good"])
    st = FeatureStats()
    st.add(example_feats)
    mean, std = st.finish()
    write_mean_std(tmp_path, mean, std)
    ds = HumanML3DDataset(tmp_path, "test", normalize=True)
    assert abs(float(ds[0].features.mean())) < 0.05
    with pytest.raises(FileNotFoundError):
        HumanML3DDataset(tmp_path, "val")


def test_stats_share_std_per_group(shared_dir, example_feats):
    st = FeatureStats()
    st.add(example_feats)
    _, std = st.finish()
    ref = np.load(shared_dir / "data" / "humanml3d_example" / "Std.npy")
    # HumanML3D's Std.npy is constant within each feature group; ours is built the same way
    for sl in (slice(4, 67), slice(67, 193), slice(193, 259)):
        assert np.ptp(std[sl]) == 0.0 and np.ptp(ref[sl]) < 1e-6
    assert read_texts is not None
