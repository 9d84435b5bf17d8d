"""Held-out families: ``exclude_families`` drops a family's clips from the G1 training data,
names the data and the families when it cannot, and a resumed run cannot change it."""

from __future__ import annotations

import json
import subprocess

import pytest

from sim.g1_motion import MotionFileError
from tests.conftest import rgd_exe
from tests.envs.motions import squat, standing, wave, write_dataset
from train.data.heldout import FamilyError, check_exclusion, parse_families
from train.envs.motion_lib import MotionLibrary, select_motions


def _of(family: str, m):
    m.meta["family"] = family
    return m


@pytest.fixture
def data(tmp_path):
    return write_dataset(tmp_path / "d", {
        "train": [standing(1.0), squat(1.0), wave(1.0), _of("squat", squat(1.0, name="squat_01"))],
        "test": [_of("wave", wave(1.0, name="wave_test"))],
    })  # fmt: skip


def test_excluded_family_is_absent_and_max_clips_counts_what_is_left(data):
    lib = MotionLibrary.from_dir(data, "train", exclude_families=("squat",))
    assert lib.names == ["stand", "wave"] and "squat" not in lib.families
    assert MotionLibrary.from_dir(data, "train", 1, ("stand",)).names == ["squat"]
    assert "wave" in MotionLibrary.from_dir(data, "test").families  # the test split keeps it
    paths = [p.name for p, _ in select_motions(data, "train", None, ("wave", "stand"))]
    assert paths == ["squat.npz", "squat_01.npz"]


def _transition(name: str, parts: tuple[str, str], shown: bool):
    """A transition clip; ``shown``: with ``meta.shown`` as rgd data build writes it now,
    else only the human clip's metadata beside it names its parts (older builds)."""
    m = _of("transition", squat(1.0, name=name))
    m.meta["source"] = {"clip": name}
    if shown:
        m.meta["shown"] = ["transition", *parts]
    return m


def test_a_held_out_family_takes_the_transitions_into_it_along(tmp_path):
    old = _transition("transition_00001", ("squat", "wave"), shown=False)
    new = _transition("transition_00000", ("stand", "wave"), shown=True)
    kept = _transition("transition_00002", ("stand", "squat"), shown=True)
    train = [standing(1.0), _of("wave", wave(1.0)), new, old, kept]
    data = write_dataset(tmp_path / "d", {"train": train})
    meta = data / "humanml3d" / "meta"
    meta.mkdir(parents=True)
    params = {"first": "squat", "second": "wave", "pair": 3}
    (meta / f"{old.name}.json").write_text(json.dumps({"family": "transition", "params": params}))
    names = [m.name for _, m in select_motions(data, "train", exclude_families=("wave",))]
    assert names == ["stand", "transition_00002"]


def test_invalid_exclusions_name_the_data_and_the_families(data):
    with pytest.raises(MotionFileError, match=r"no clips of the families \['backflip'\].*squat"):
        MotionLibrary.from_dir(data, "train", exclude_families=("backflip",))
    with pytest.raises(MotionFileError, match="leaves no clips"):
        MotionLibrary.from_dir(data, "train", exclude_families=("stand", "squat", "wave"))
    with pytest.raises(FamilyError, match="no family labels"):
        check_exclusion(("spin",), ["spin", None], "somewhere")
    assert parse_families(" spin, backflip ,,") == ("spin", "backflip")


def _teacher(data, out, *extra):
    return subprocess.run(
        [*rgd_exe(), "train", "teacher", "--data", str(data), "--preset", "quick",
         "--out", str(out), "--quiet", *extra],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_teacher_cli_excludes_and_refuses_to_resume_with_another_exclusion(data, tmp_path):
    import torch

    r = _teacher(data, tmp_path / "bad", "--exclude-families", "backflip")
    assert r.returncode == 2 and "backflip" in r.stderr, r.stderr[-1500:]
    out = tmp_path / "run"  # the data has no val split: evaluate on test
    r = _teacher(data, out, "--exclude-families", "wave", "--stage1-iters", "1",
                 "--stage2-iters", "0", "--set", "eval_split=test")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert torch.load(out / "teacher.pt", weights_only=False)["exclude_families"] == ["wave"]
    r = _teacher(data, out, "--resume", "--exclude-families", "squat")
    assert r.returncode == 2 and "exclude_families=['wave']" in r.stderr, r.stderr[-1500:]


def test_families_keeps_only_theirs_and_all_spans_every_split(data):
    lib = MotionLibrary.from_dir(data, "all", families=("squat", "wave"))
    assert sorted(lib.names) == ["squat", "squat_01", "wave", "wave_test"]
    assert MotionLibrary.from_dir(data, "test", families=("wave",)).names == ["wave_test"]
    with pytest.raises(MotionFileError, match=r"no clips of the families \['spin'\].*squat"):
        MotionLibrary.from_dir(data, "train", families=("spin",))


def test_a_split_the_data_does_not_list_is_refused_not_read_as_every_clip(data):
    with pytest.raises(MotionFileError, match=r"no split 'tset' \(it lists test, train; or 'all'"):
        MotionLibrary.from_dir(data, "tset")
    (data / "g1" / "test.txt").unlink()
    (data / "g1" / "train.txt").unlink()  # a folder without listings: every clip, as before
    assert len(MotionLibrary.from_dir(data, "test").names) == 5


def test_teacher_cli_refuses_a_family_weight_without_clips_and_writes_nothing(data, tmp_path):
    out = tmp_path / "w"
    r = _teacher(data, out, "--set", 'env.clip_family_weights={"spin": 3}')
    assert r.returncode == 2 and "['spin'] to weight" in r.stderr, r.stderr[-1500:]
    assert "squat" in r.stderr and not out.exists()
