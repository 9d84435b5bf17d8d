"""``rgd train student --set``: any config field, recorded in the resolved config; an unknown
one, or one on a resumed run, is a one-line error before anything runs."""

from __future__ import annotations

import json

import pytest
import typer

import train.student.config  # noqa: F401  (registers the presets)
from rgd.cli.train_student import _config


def test_set_reaches_nested_fields(tmp_path):
    cfg = _config("quick", tmp_path / "s", False, {"teacher": "t", "data": "d"},
                  ["dagger.beta_end=0.2", "num_envs=4"])  # fmt: skip
    assert cfg.dagger.beta_end == 0.2 and cfg.num_envs == 4


@pytest.mark.parametrize("item", ["dagger.beta_edn=0.2", "dager.beta_end=0.2", "novalue"])
def test_a_bad_set_is_refused(tmp_path, item, capsys):
    with pytest.raises(typer.Exit):
        _config("quick", tmp_path / "s", False, {"teacher": "t", "data": "d"}, [item])
    assert "invalid student options" in capsys.readouterr().err


def _saved_run(tmp_path, **fields):
    cfg = _config("quick", tmp_path / "s", False, {"teacher": "t", "data": "d", **fields})
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "config.json").write_text(json.dumps(cfg.model_dump(mode="json")))
    return cfg


def test_set_on_a_resumed_run_is_refused(tmp_path, capsys):
    _saved_run(tmp_path)
    with pytest.raises(typer.Exit):
        _config("quick", tmp_path / "s", True, {}, ["num_envs=4"])
    assert "keeps its config" in capsys.readouterr().err


def test_a_resumed_copy_writes_to_itself_not_the_original(tmp_path):
    cfg = _config("quick", tmp_path / "a", False, {"teacher": "t", "data": "d"})
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "config.json").write_text(json.dumps(cfg.model_dump(mode="json")))
    assert _config("quick", copy, True, {}).out == str(copy)


@pytest.mark.parametrize(
    ("given", "said"),
    [({"kind": "diffusion"}, "kind='mlp', not 'diffusion'"),
     ({"family_teachers": {"march": "g.pt"}}, "family_teachers={}, not {'march': 'g.pt'}")],
)  # fmt: skip
def test_a_resume_refuses_another_kind_or_teachers_than_the_runs(tmp_path, capsys, given, said):
    _saved_run(tmp_path, kind="mlp")
    assert _config("quick", tmp_path / "s", True, {"kind": "mlp"}).net.kind == "mlp"
    assert _config("quick", tmp_path / "s", True, {}).net.kind == "mlp"  # --kind left out
    with pytest.raises(typer.Exit):
        _config("quick", tmp_path / "s", True, given)
    assert said in capsys.readouterr().err


def test_family_teacher_option_names_one_teacher_per_family(capsys):
    from rgd.cli.train_student import family_teacher_fields

    got = family_teacher_fields(["walk_forward,march=g.pt", "wave_right=w.pt"])
    assert got == {"family_teachers": {"walk_forward": "g.pt", "march": "g.pt",
                                       "wave_right": "w.pt"}}  # fmt: skip
    for bad, said in [(["march"], "FAMILY[,FAMILY...]=TEACHER_FILE"),
                      (["march=a.pt", "march=b.pt"], "march is given two teachers")]:  # fmt: skip
        with pytest.raises(typer.Exit):
            family_teacher_fields(bad)
        assert said in capsys.readouterr().err


def test_a_resume_reads_teacher_and_data_from_the_run_a_new_run_needs_them(tmp_path, capsys):
    _saved_run(tmp_path)
    cfg = _config("quick", tmp_path / "s", True, {})
    assert (cfg.teacher, cfg.data) == ("t", "d")
    assert _config("quick", tmp_path / "s", True, {"data": "moved"}).data == "moved"
    with pytest.raises(typer.Exit):
        _config("quick", tmp_path / "new", False, {"data": "d"})
    assert "missing --teacher: a new run needs them" in capsys.readouterr().err
    with pytest.raises(typer.Exit):
        _config("quick", tmp_path / "new", False, {})
    assert "missing --teacher and --data" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_the_default_preset_is_the_shipped_students_recipe():
    """``rgd train student`` with no ``--set`` trains what artifacts/default ships (net and
    DAgger), apart from the machine's thread count."""
    from pathlib import Path

    from rgd.config import preset

    manifest = Path(__file__).resolve().parents[2] / "artifacts/default/manifest.json"
    shipped = json.loads(manifest.read_text())
    tc = shipped["training_config"]["student"]
    cfg = preset("train.student", "default")
    assert cfg.net.model_dump() == {**cfg.net.model_dump(), **tc["net"]}
    assert cfg.dagger.model_dump() == tc["dagger"]
    assert (cfg.iterations, cfg.num_envs) == (tc["iterations"], tc["num_envs"])
