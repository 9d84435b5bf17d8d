"""Dataset folders fail fast with the path and the reason; batches are deterministic and
shard exactly."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from train.language.data import (
    BatchPlan,
    DataError,
    crop_window,
    load_data,
    resolve_data_dir,
    shard,
)


@pytest.fixture
def copy(tiny_data, tmp_path):
    dst = tmp_path / "humanml3d"
    shutil.copytree(tiny_data, dst)
    return dst


def test_loads_the_tiny_library(tiny_data):
    d = load_data(tiny_data)
    assert d.format == "humanml3d" and d.feature_dim == 263
    assert {k: len(v) for k, v in d.splits.items()} == {"train": 12, "val": 12, "test": 12}
    assert all(c.captions and c.family for c in d.split("train"))
    assert len(d.content_hash()) == 64


def test_excluded_families_leave_training_and_validation_not_test(tiny_data):
    full, d = load_data(tiny_data), load_data(tiny_data, exclude_families=("backflip", "clap"))
    for split in ("train", "val"):
        fams = {c.family for c in d.split(split)}
        assert fams == {c.family for c in full.split(split)} - {"backflip", "clap"}
    assert {c.name for c in d.split("test")} == {c.name for c in full.split("test")}
    assert d.content_hash() != full.content_hash()
    with pytest.raises(DataError, match=r"no clips of the families \['spin'\].*backflip"):
        load_data(tiny_data, exclude_families=("spin",))


def test_a_held_out_family_takes_the_transitions_that_show_it_along(tmp_path):
    """ "jump forward, then spin" teaches a spin: excluding spin drops it from train and val."""
    from train.data.synth import build_library
    from train.data.synth.config import SynthConfig

    root = tmp_path / "humanml3d"
    fams = ("transition", "spin", "walk_forward")
    build_library(root, SynthConfig(clips_per_family=18, families=fams, workers=1))
    full, d = load_data(root), load_data(root, exclude_families=("spin",))
    shows_spin = [c for sp in ("train", "val") for c in full.split(sp) if "spin" in c.shown]
    assert {c.family for c in shows_spin} == {"spin", "transition"}  # the data has the case
    for split in ("train", "val"):
        assert not [c.name for c in d.split(split) if "spin" in c.shown]
        kept = {c.name for c in d.split(split) if c.family == "transition"}
        assert kept and kept < {c.name for c in full.split(split) if c.family == "transition"}


def test_a_build_output_folder_resolves_to_its_humanml3d(tiny_data):
    assert resolve_data_dir(str(tiny_data.parent)) == tiny_data.resolve()


def test_missing_folder_and_missing_files(copy, tmp_path):
    with pytest.raises(DataError, match="no such dataset folder"):
        resolve_data_dir(str(tmp_path / "nope"))
    (copy / "Mean.npy").unlink()
    with pytest.raises(DataError, match=r"Mean\.npy: missing"):
        load_data(copy)


def test_missing_split_file(copy):
    (copy / "train.txt").unlink()
    with pytest.raises(DataError, match=r"train\.txt: missing split file"):
        load_data(copy)


def test_mismatched_feature_size_names_the_clip(copy):
    name = (copy / "train.txt").read_text().split()[0]
    path = copy / "new_joint_vecs" / f"{name}.npy"
    np.save(path, np.zeros((60, 200), dtype=np.float32))
    with pytest.raises(DataError, match=f"{name}.npy: wrong feature size 200, expected 263"):
        load_data(copy)


def test_empty_captions_name_the_file(copy):
    name = (copy / "val.txt").read_text().split()[1]
    (copy / "texts" / f"{name}.txt").write_text("\n\n")
    with pytest.raises(DataError, match=f"{name}.txt: no captions"):
        load_data(copy)


def test_missing_feature_file(copy):
    name = (copy / "test.txt").read_text().split()[0]
    (copy / "new_joint_vecs" / f"{name}.npy").unlink()
    with pytest.raises(DataError, match=f"{name}.npy: missing feature file"):
        load_data(copy)


def test_batch_plan_is_a_function_of_seed_and_step():
    a, b = BatchPlan(10, 4, seed=1), BatchPlan(10, 4, seed=1)
    assert [a.indices(s).tolist() for s in (1, 2, 3)] == [b.indices(s).tolist() for s in (1, 2, 3)]
    assert b.indices(7).tolist() == BatchPlan(10, 4, seed=1).indices(7).tolist()  # random access
    epoch = np.concatenate([a.indices(s) for s in (1, 2)] + [a.indices(3)[:2]])
    assert sorted(epoch.tolist()) == list(range(10))  # each epoch is a permutation
    assert a.indices(1).tolist() != BatchPlan(10, 4, seed=2).indices(1).tolist()


def test_shards_concatenate_to_the_global_batch():
    rows = np.arange(8)
    assert np.concatenate([shard(rows, r, 2) for r in range(2)]).tolist() == rows.tolist()
    with pytest.raises(ValueError):
        shard(np.arange(7), 0, 2)


def test_crop_window():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = crop_window(103, 64, rng, unit=4)
        assert b - a == 64 and a % 4 == 0 and b <= 103
    assert crop_window(50, 64, rng, unit=4) == (0, 48)
