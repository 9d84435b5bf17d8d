"""A student trained on the latents of a shipped generator (``--generator ARTIFACT``, no
autoencoder or language runs) ships beside that generator, byte for byte; an export beside
another generator, or of a student that read encoded latents, is refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from policies.artifact import load_artifact
from policies.export import ExportError, export_random, export_with_language
from policies.manifest import DECODER_FILE, GENERATOR_FILE, MANIFEST_FILE, ArtifactError
from tests.student.conftest import quick_student_config
from train.student.export import export_student, load_student
from train.student.latents import LatentError
from train.student.runner import run_train_student


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """Stands in for artifacts/default: an artifact with a generator and a decoder."""
    return export_random(tmp_path_factory.mktemp("shipped") / "art", seed=0, preset="quick")


@pytest.fixture(scope="module")
def on_shipped(student_data, teacher_file, shipped, tmp_path_factory):
    out = tmp_path_factory.mktemp("onshipped") / "run"
    cfg = quick_student_config(student_data, teacher_file, None, out, iterations=2,
                               generator=str(shipped), latents="generate")  # fmt: skip
    return out, run_train_student(cfg)


def test_it_trains_without_an_autoencoder_and_ships_the_generator_as_is(on_shipped, shipped):
    out, res = on_shipped
    _, blob = load_student(out / "student.pt")
    assert blob["latent_sources"] == ["generate"] and blob["train_config"]["autoencoder"] is None
    art = load_artifact(res["artifact"])  # the daemon's loader, generator included
    assert art.generator is not None
    src = json.loads((shipped / MANIFEST_FILE).read_text())
    new = json.loads((out / "artifact" / MANIFEST_FILE).read_text())
    for f in (GENERATOR_FILE, DECODER_FILE):
        assert (out / "artifact" / f).read_bytes() == (shipped / f).read_bytes()
        assert new["files"][f] == src["files"][f]
    for k in ("generator", "decoder", "text_encoder"):
        assert new[k] == src[k]
    assert new["training_config"]["generator_artifact"] == src["name"]
    assert new["student"]["kind"] == "diffusion"


def test_a_student_artifact_passes_its_generator_origin_on(on_shipped, shipped, tmp_path):
    """A student shipped beside a student artifact's generator (as S6 beside S5's) names
    the language-side artifact the generator came from, and the copies it went through."""
    out, res = on_shipped
    again = export_student(out, out=tmp_path / "again", generator=res["artifact"])
    first = json.loads((Path(res["artifact"]) / MANIFEST_FILE).read_text())
    tc = json.loads((again / MANIFEST_FILE).read_text())["training_config"]
    src = json.loads((shipped / MANIFEST_FILE).read_text())
    assert tc["generator_artifact"] == src["name"] and tc["generator"] == str(res["artifact"])
    assert tc["generator_run"] == first["training_config"]["generator_run"]
    assert tc["generator_via"] == [first["name"]]


def test_another_generator_is_refused_by_its_hash(on_shipped, tmp_path):
    out, _ = on_shipped
    other = export_random(tmp_path / "other", seed=1, preset="quick")
    with pytest.raises(ExportError, match="sha256"):
        export_student(out, out=tmp_path / "art", generator=other)
    assert not (tmp_path / "art").exists()


def test_a_student_of_encoded_latents_is_refused_beside_an_artifact_generator(
    student_data, teacher_file, autoencoder_run, shipped, tmp_path
):
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               iterations=1, export=False)  # fmt: skip
    run_train_student(cfg)
    with pytest.raises(ExportError, match="encoded by autoencoder"):
        export_student(tmp_path / "run", out=tmp_path / "art", generator=shipped)


def test_encoded_latents_without_an_autoencoder_are_refused(student_data, teacher_file, tmp_path):
    cfg = quick_student_config(student_data, teacher_file, None, tmp_path / "r", latents="encode")
    with pytest.raises(LatentError, match="need --autoencoder"):
        run_train_student(cfg)
    assert not (tmp_path / "r" / "checkpoints").exists()


def test_a_corrupt_or_same_language_source_is_refused(on_shipped, shipped, tmp_path):
    out, _ = on_shipped
    student, _ = load_student(out / "student.pt")
    bad = tmp_path / "bad"
    shutil.copytree(shipped, bad)
    with (bad / GENERATOR_FILE).open("r+b") as f:
        f.seek(100)
        f.write(b"\x00\x01\x02")
    with pytest.raises(ArtifactError, match=GENERATOR_FILE):
        export_with_language(tmp_path / "new", student, bad, name="x")
    with pytest.raises(ExportError, match="cannot overwrite"):
        export_with_language(bad, student, bad, name="x")


def test_cli_without_autoencoder_generates_from_the_artifact(
    student_data, teacher_file, shipped, tmp_path
):
    from typer.testing import CliRunner

    import rgd.cli.train_student  # noqa: F401  (registers the command)
    from rgd.cli.app import app

    r = CliRunner().invoke(app, ["train", "student", "--teacher", str(teacher_file), "--data",
                                 str(student_data), "--generator", str(shipped), "--preset",
                                 "quick", "--iterations", "1", "--out", str(tmp_path / "s"),
                                 "--quiet"])  # fmt: skip
    assert r.exit_code == 0, r.output
    cfg = json.loads((tmp_path / "s" / "config.json").read_text())
    assert cfg["latents"] == "generate" and cfg["autoencoder"] is None
    assert load_artifact(tmp_path / "s" / "artifact").manifest.generator.cfg_scale is not None
