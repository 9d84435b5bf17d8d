"""Quick end to end on the tiny library: autoencoder -> generator -> evaluator -> evaluation
-> artifact, loaded with the daemon's loader."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.train_language.conftest import FAMILIES, small
from train.language.autoencoder import run_train_autoencoder
from train.language.data import load_data
from train.language.evaluator import run_train_evaluator
from train.language.generation_eval import markdown, run_eval_generation
from train.language.generator import run_train_generator

STEPS = 40


def _losses(run) -> list[float]:
    rows = [json.loads(x) for x in (run / "train_log.jsonl").read_text().splitlines()]
    return [r["train/loss"] for r in rows if "train/loss" in r]


@pytest.fixture(scope="module")
def runs(tiny_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("lang")
    kw = {"steps": STEPS, "batch_size": 8, "val_every": STEPS}
    ae = run_train_autoencoder(small("train.autoencoder", root / "ae", tiny_data, **kw,
                                     window_frames=32))  # fmt: skip
    gen = run_train_generator(small("train.generator", root / "gen", tiny_data, **kw,
                                    autoencoder=str(root / "ae")))  # fmt: skip
    ev = run_train_evaluator(small("train.evaluator", root / "ev", tiny_data, **kw))
    return root, {"ae": ae, "gen": gen, "ev": ev}


def test_each_stage_trains(runs):
    root, res = runs
    for name in ("ae", "gen", "ev"):
        assert res[name]["status"] == "done" and res[name]["step"] == STEPS
        loss = _losses(root / name)
        assert len(loss) == STEPS and np.mean(loss[:10]) > np.mean(loss[-10:]), name
        assert (root / name / "model.pt").is_file() and (root / name / "config.json").is_file()
        assert any((root / name / "tb").iterdir())  # TensorBoard events
    assert res["ae"]["val"]["val/joint_err_m"] < 0.5
    log = [json.loads(x) for x in (root / "gen" / "train_log.jsonl").read_text().splitlines()]
    assert any("perf/text_captions_per_s" in r for r in log)  # cache throughput is logged
    assert all(r["perf/train_samples_per_s"] > 0 for r in log if "train/loss" in r)


@pytest.fixture(scope="module")
def evaluation(runs):
    import train.language.config  # noqa: F401
    from rgd.config import preset

    root, _ = runs
    cfg = preset("eval.generation", "quick", generator=str(root / "gen"),
                 evaluator=str(root / "ev"), mm_texts=4)  # fmt: skip
    return run_eval_generation(cfg)


def test_evaluation_reports_both_rows(evaluation, runs):
    root, _ = runs
    saved = json.loads((root / "gen" / "eval" / "generation_eval.json").read_text())
    for row in ("ground_truth", "reconstruction", "generator"):
        for m in ("r_precision_top1", "r_precision_top3", "fid", "mm_dist", "diversity"):
            v = saved[row][m]
            assert math.isfinite(v) and len(saved[row]["replications"][m]) == 2, (row, m)
            assert math.isfinite(saved[row]["ci95"][m])
        assert 0.0 <= saved[row]["r_precision_top1"] <= saved[row]["r_precision_top3"] <= 1.0
    assert saved["generator"]["multimodality"] >= 0.0
    fams = {c.family for c in load_data(Path(saved["data"])).split("test")}
    assert set(saved["families"]) == fams and set(FAMILIES) <= fams  # + mirrored families
    gz = saved["generalization"]
    assert gz["leaked_into_training"] == [] and gz["prompts"] > 10
    assert {it["family"] for it in gz["items"]} <= fams
    assert 0.0 <= gz["accuracy"] <= 1.0
    assert 0.0 <= gz["nearest_caption_accuracy"] <= 1.0  # the text encoder's own reference
    assert all(it["nearest_caption_family"] in fams for it in gz["items"])
    table = markdown(saved)
    assert "| Ground Truth |" in table and "| rgd generator |" in table
    assert (root / "gen" / "eval" / "generation_eval.md").read_text() == table
    missed = [it for it in gz["items"] if it["accuracy"] < 1.0]
    assert (f"Missed prompts ({len(missed)};" in table) == bool(missed)
    assert all(f"| {it['text']} | {it['category']} | {it['family']} |" in table for it in missed)


def test_gallery_renders_decoded_skeletons(tiny_data, tmp_path):
    import imageio.v3 as iio

    from sim.human_features import features_to_joints
    from train.language.render import render_pair

    clip = load_data(tiny_data).split("test")[0]
    joints = features_to_joints(clip.features[:12])
    p = render_pair(joints, joints[::-1], clip.captions[0], tmp_path / "g.mp4")
    frames = iio.imread(p)
    assert frames.shape == (12, 360, 640, 3) and frames.std() > 1.0


def test_export_and_load_with_the_daemons_loader(evaluation, runs, tmp_path):
    from policies.artifact import load_artifact
    from train.language.export import run_export_language
    from train.language.models import load_generator

    root, _ = runs
    art = run_export_language(root / "gen", tmp_path / "art", student_preset="quick")
    m = json.loads((art / "manifest.json").read_text())
    assert "untrained placeholder" in m["training_config"]["student"]
    g = m["metrics"]["generation"]
    assert g["generator"]["r_precision_top3"]["mean"] == evaluation["generator"]["r_precision_top3"]
    loaded = load_artifact(art)
    text = "a person waves their right hand"
    tokens = loaded.generator.generate(text, 2.0, seed=3)
    assert tokens.shape == (10, 64) and loaded.decoder.decode(tokens).shape == (40, 263)
    gen, _, _ = load_generator(root / "gen")  # the artifact holds the trained weights
    f = loaded.generator.encoder.encode(text)
    eager = gen.sample(f.pooled[None], f.tokens[None], f.mask[None], 10, seed=3)
    assert torch.allclose(torch.from_numpy(tokens), eager, atol=1e-4)


def test_export_guidance_must_match_the_shipped_evaluation(evaluation, runs, tmp_path):
    """--cfg-scale sets the guidance the daemon samples at; the manifest's metrics must have
    been measured at it (the run's own eval used the config's guidance)."""
    from policies.artifact import load_artifact
    from policies.export import ExportError
    from train.language.export import run_export_language

    root, _ = runs
    own = json.loads((root / "gen" / "config.json").read_text())
    assert own["net"]["cfg_scale"] != 1.5
    with pytest.raises(ExportError, match="measured at guidance"):
        run_export_language(
            root / "gen", tmp_path / "refused", cfg_scale=1.5, student_preset="quick"
        )
    assert not (tmp_path / "refused" / "manifest.json").exists()
    saved = json.loads((root / "gen" / "eval" / "generation_eval.json").read_text())
    ej = tmp_path / "eval_1.5.json"  # an evaluation run at --cfg-scale 1.5
    ej.write_text(json.dumps({**saved, "config": {**saved["config"], "cfg_scale": 1.5}}))
    art = run_export_language(
        root / "gen", tmp_path / "art", cfg_scale=1.5, eval_json=ej, student_preset="quick"
    )
    assert json.loads((art / "manifest.json").read_text())["generator"]["cfg_scale"] == 1.5
    assert load_artifact(art).generator.cfg_scale == 1.5


def test_export_refuses_another_frame_rate(runs, tmp_path):
    from policies.export import ExportError
    from train.language.export import run_export_language

    root, _ = runs
    st = torch.load(root / "gen" / "model.pt", weights_only=False)
    (tmp_path / "g30").mkdir()
    torch.save({**st, "fps": 30.0}, tmp_path / "g30" / "model.pt")
    with pytest.raises(ExportError, match="30.0 fps"):
        run_export_language(tmp_path / "g30", tmp_path / "art")


def test_export_records_the_families_the_language_side_never_saw(runs, tmp_path):
    """A student trained on this artifact's latents reads from here what its generator and
    autoencoder held out (the "Never seen" column of rgd eval ablations)."""
    from train.language.export import run_export_language

    root, _ = runs
    st = torch.load(root / "gen" / "model.pt", weights_only=False)
    held = {"exclude_families": ["backflip"]}
    st["train_config"] = {**st.get("train_config", {}), **held}
    st["autoencoder"]["train_config"] = {**st["autoencoder"].get("train_config", {}), **held}
    (tmp_path / "gx").mkdir()
    torch.save(st, tmp_path / "gx" / "model.pt")
    art = run_export_language(tmp_path / "gx", tmp_path / "art", student_preset="quick")
    m = json.loads((art / "manifest.json").read_text())
    assert m["training_config"]["excluded_families"] == {
        "autoencoder": ["backflip"],
        "generator": ["backflip"],
    }
    art = run_export_language(root / "gen", tmp_path / "all", student_preset="quick")
    m = json.loads((art / "manifest.json").read_text())
    assert m["training_config"]["excluded_families"] == {"autoencoder": [], "generator": []}
    # a generator saved before its autoencoder entry kept the config: the run it names says
    ae = torch.load(root / "ae" / "model.pt", weights_only=False)
    (tmp_path / "aex").mkdir()
    torch.save(
        {**ae, "train_config": {**ae["train_config"], **held}}, tmp_path / "aex" / "model.pt"
    )
    del st["autoencoder"]["train_config"]
    st["autoencoder"]["path"] = str(tmp_path / "aex")
    torch.save(st, tmp_path / "gx" / "model.pt")
    art = run_export_language(tmp_path / "gx", tmp_path / "old", student_preset="quick")
    m = json.loads((art / "manifest.json").read_text())
    assert m["training_config"]["excluded_families"]["autoencoder"] == ["backflip"]


def _generated(root, **over) -> np.ndarray:
    """Two motions of the first test caption from the quick runs, fixed noise."""
    import train.language.config  # noqa: F401
    from rgd.config import preset
    from train.language.eval_context import generate, load_context

    cfg = preset("eval.generation", "quick", generator=str(root / "gen"),
                 evaluator=str(root / "ev"), **over)  # fmt: skip
    ctx = load_context(cfg)
    texts = [ctx.items[0].captions[0]] * 2
    return np.concatenate(generate(ctx, texts, [6, 6], (1, 2)))


def test_evaluation_samples_in_the_order_asked(runs):
    """``order`` reaches the sampler: the same noise in MAR's iterative order gives other
    motions than the daemon's temporal order; temporal twice gives the same."""
    root, _ = runs
    out = {order: _generated(root, order=order) for order in ("temporal", "iterative", None)}
    assert np.array_equal(out["temporal"], out[None])  # the quick preset's order is temporal
    assert out["iterative"].shape == out["temporal"].shape
    assert not np.allclose(out["iterative"], out["temporal"])


def test_evaluation_samples_at_the_temperature_asked(runs):
    """``temperature`` reaches the sampler: the quick preset's own 1.0 gives what unset gives,
    a colder head other motions from the same noise."""
    root, _ = runs
    out = {t: _generated(root, temperature=t) for t in (1.0, 0.5, None)}
    assert np.array_equal(out[1.0], out[None])
    assert not np.allclose(out[0.5], out[1.0])
