"""Exporting a trained student: the artifact loads as the daemon loads it, its manifest
carries the training config, data hash and commit, and a student trained against another
observation layout is refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.artifact import load_artifact
from policies.export import ExportError
from policies.observation import HISTORY_DIM, LATENT_DIM
from tests.student.conftest import quick_student_config
from train.envs.motion_lib import select_motions
from train.student.export import export_student, load_student
from train.student.runner import data_hash, run_train_student


@pytest.fixture(scope="module")
def trained(student_data, autoencoder_run, teacher_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("trained") / "run"
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, out, iterations=2)
    res = run_train_student(cfg)
    return out, res


def test_artifact_manifest_and_parity(trained, student_data):
    out, res = trained
    assert res["artifact"] == str(out / "artifact")
    art = load_artifact(out / "artifact", load_generator=False)
    m = art.manifest
    assert m.student.kind == "diffusion" and m.student.condition == "latent"
    assert m.training_config["student"]["data"] == str(student_data)
    assert m.training_config["iteration"] == 2
    assert "placeholder" in m.training_config["generator"]
    paths = [p for p, _ in select_motions(student_data, "train", 4)]
    assert m.data_hash == data_hash(paths) and len(m.data_hash) == 64
    assert m.code_commit
    # the exported student acts as the trained one (DDIM from zero noise)
    student, _ = load_student(out / "student.pt")
    rng = np.random.default_rng(0)
    h = rng.standard_normal(HISTORY_DIM).astype(np.float32)
    z = rng.standard_normal(LATENT_DIM).astype(np.float32)
    want = student.sample(torch.from_numpy(h)[None], torch.from_numpy(z)[None],
                          torch.zeros(1, 23), m.ddim_steps)[0].numpy()  # fmt: skip
    np.testing.assert_allclose(art.student.act(h, z), want, rtol=1e-4, atol=1e-4)


def test_export_refuses_a_student_of_another_observation_layout(trained, tmp_path):
    out, _ = trained
    blob = torch.load(out / "student.pt", weights_only=False)
    blob["layout"] = {**blob["layout"], "history_len": 5, "history_dim": 375}
    run = tmp_path / "other"
    run.mkdir()
    torch.save(blob, run / "student.pt")
    with pytest.raises(
        ExportError, match=r"manifest.observation: .*\['history_dim', 'history_len'\]"
    ):
        export_student(run)
    assert not (run / "artifact" / "manifest.json").exists()
    blob["layout"] = {**blob["layout"], "history_len": 10, "history_dim": 750,
                      "proprio_terms": blob["layout"]["proprio_terms"][::-1]}  # fmt: skip
    torch.save(blob, run / "student.pt")
    with pytest.raises(ExportError, match="proprio_terms"):
        export_student(run)


def test_manifest_records_which_parts_were_trained_without_the_heldout_families(
    trained, student_data, autoencoder_run, teacher_file, tmp_path
):
    from train.compare.ablations import parts_that_saw

    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               iterations=1, exclude_families=("wave",))  # fmt: skip
    res = run_train_student(cfg)
    m = load_artifact(res["artifact"], load_generator=False).manifest
    assert m.training_config["excluded_families"] == {
        "student": ["wave"],
        "teacher": [],
        "autoencoder": [],
    }  # the fixtures' teacher and autoencoder saw every family; no generator was given
    assert parts_that_saw(m, ("wave",)) == ["autoencoder", "generator", "teacher"]
    full = load_artifact(trained[0] / "artifact", load_generator=False).manifest
    assert m.data_hash != full.data_hash
    assert parts_that_saw(full, ("wave",)) == ["autoencoder", "generator", "teacher", "student"]


def _generator_run(root, ae_run, nudge: float = 0.0):
    """A quick-size (untrained) generator run on ``ae_run``'s autoencoder, its weights
    ``nudge``d to stand for another autoencoder."""
    from policies.generator import MaskedAutoregressiveGenerator
    from rgd.config import preset
    from train.language.models import read_model, save_model

    cfg = preset("net.generator", "quick")
    torch.manual_seed(1)
    ae = read_model(ae_run, "autoencoder")
    sd = {k: v + nudge if v.is_floating_point() else v for k, v in ae["state_dict"].items()}
    run = root / f"gen{nudge}"
    run.mkdir()
    save_model(run, "generator", MaskedAutoregressiveGenerator(cfg), cfg, step=7, complete=True,
               autoencoder={**ae, "state_dict": sd, "path": str(ae_run)})  # fmt: skip
    return run


def test_export_student_ships_a_generator_on_its_own_autoencoder_only(
    trained, autoencoder_run, tmp_path
):
    """``rgd train export-student --generator``: a student trained on encoded latents gets the
    language side's generator; one trained on another autoencoder is refused, naming it."""
    from typer.testing import CliRunner

    import rgd.cli.train_student  # noqa: F401  (registers the command)
    from rgd.cli.app import app

    out, _ = trained
    good = _generator_run(tmp_path, autoencoder_run)
    r = CliRunner().invoke(app, ["train", "export-student", "--run", str(out), "--generator",
                                 str(good), "--out", str(tmp_path / "art")])  # fmt: skip
    assert r.exit_code == 0, r.output
    art = load_artifact(tmp_path / "art")
    assert art.manifest.training_config["generator"] == str(good)
    assert art.manifest.training_config["generator_step"] == 7
    assert art.generator is not None
    other = _generator_run(tmp_path, autoencoder_run, nudge=1e-3)
    with pytest.raises(ExportError, match="trained on autoencoder .* not on the student's"):
        export_student(out, out=tmp_path / "art2", generator=other)
    assert not (tmp_path / "art2" / "manifest.json").exists()


def test_tracking_results_go_into_the_manifest_and_another_students_are_refused(
    trained, student_data, tmp_path
):
    import json

    from train.eval_tracking.config import EvalTrackingConfig
    from train.eval_tracking.runner import run_eval_tracking

    out, _ = trained
    res_json = tmp_path / "track.json"
    cfg = EvalTrackingConfig(artifacts=str(out / "artifact"), data=str(student_data),
                             split="train", clips=2, json_path=str(res_json))  # fmt: skip
    r = run_eval_tracking(cfg)
    p = export_student(out, out=tmp_path / "art", tracking=[res_json])
    t = load_artifact(p, load_generator=False).manifest.metrics["tracking"]
    assert list(t) == ["in_process/generate"]
    row = t["in_process/generate"]
    assert (row["clips"], row["success"], row["e_mpkpe"]) == (2, r["success"], r["e_mpkpe"])
    assert row["measured_on"] == str(out / "artifact") and row["split"] == "train"
    other = json.loads(res_json.read_text())
    other["student"] = "mlp"
    (tmp_path / "mlp.json").write_text(json.dumps(other))
    with pytest.raises(ExportError, match="measured a mlp student, this one is diffusion"):
        export_student(out, out=tmp_path / "art2", tracking=[tmp_path / "mlp.json"])
    (tmp_path / "junk.json").write_text("{}")
    with pytest.raises(ExportError, match="junk.json: not an `rgd eval tracking --json`"):
        export_student(out, out=tmp_path / "art3", tracking=[tmp_path / "junk.json"])


def test_a_run_whose_scripted_sources_changed_is_exported_in_a_fresh_process(
    student_data, autoencoder_run, teacher_file, tmp_path, monkeypatch
):
    """TorchScript reads ``policies/`` from disk at export, at the line numbers imported at
    the start: after an edit mid-run the export goes to a new interpreter, and says so."""
    import train.student.export as export_mod
    import train.student.runner as runner
    from train.student.fresh_export import changed_sources, policy_source_stamps

    now = policy_source_stamps()
    assert changed_sources(now) == []
    edited = {**now, "student_fast.py": (0, 0), "gone.py": (1, 1)}
    assert changed_sources(edited) == ["gone.py", "student_fast.py"]

    def in_this_process(*a, **k):
        raise AssertionError("exported from the stale in-process code")

    monkeypatch.setattr(export_mod, "export_student", in_this_process)
    monkeypatch.setattr(runner, "policy_source_stamps", lambda: edited)
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "run",
                               iterations=1)  # fmt: skip
    res = run_train_student(cfg)
    assert res["changed_sources"] == ["gone.py", "student_fast.py"]
    art = load_artifact(res["artifact"], load_generator=False)
    assert art.manifest.training_config["iteration"] == 1
