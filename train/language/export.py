"""Export a trained generator (and its autoencoder's decoder) as a deployable artifact.

The artifact format needs a student too. Until the control side trains one, an *untrained*
student of the preset's size (``policies.export.random_modules``) is written, and the
manifest's ``training_config.student`` says so plainly; the control side re-exports with its
trained student.
"""

from __future__ import annotations

import json
from pathlib import Path

from train.language.models import autoencoder_excluded, excluded_families, load_generator
from train.language.report import RESULT_JSON, ROWS

PLACEHOLDER = (
    "untrained placeholder (policies.export.random_modules); re-export with a trained student"
)
HEADLINE = ("r_precision_top1", "r_precision_top2", "r_precision_top3", "fid", "mm_dist",
            "diversity", "multimodality")  # fmt: skip


def generation_metrics(eval_json: Path | None) -> dict:
    """The manifest's ``metrics``: headline means and intervals of each row, and goals."""
    if eval_json is None or not eval_json.is_file():
        return {}
    r = json.loads(eval_json.read_text())
    out: dict = {"protocol": "Guo et al. (rgd evaluator)", "data": r["data"], "split": r["split"],
                 "clips": r["clips"], "replications": r["replications"],
                 "reference_split": r["reference_split"]}  # fmt: skip
    for row in ROWS:
        res = r[row]
        out[row] = {m: {"mean": res[m], "ci95": res["ci95"][m]} for m in HEADLINE if m in res}
    if r.get("generalization"):
        g = r["generalization"]
        out["generalization"] = {"accuracy": g["accuracy"], "prompts": g["prompts"],
                                 "by_category": g["by_category"]}  # fmt: skip
    out["goals"] = r.get("goals", {})
    return {"generation": out}


def run_export_language(
    generator_run: str | Path,
    out_dir: str | Path,
    *,
    name: str | None = None,
    eval_json: str | Path | None = None,
    student_preset: str = "default",
    evaluator_run: str | None = None,
    cfg_scale: float | None = None,
) -> Path:
    """Write the artifact to ``out_dir`` and return it (checked by re-reading, as the daemon
    does). ``cfg_scale``: the guidance the daemon will sample at (default: the run's config);
    the evaluation written into the manifest must have been measured at it."""
    from policies.export import ExportError, export_artifact, random_modules
    from policies.observation import FEATURE_FPS

    gen, ae, st = load_generator(generator_run)
    if st.get("fps", FEATURE_FPS) != FEATURE_FPS:
        raise ExportError(
            f"{generator_run}: trained on {st.get('fps')} fps features; artifacts are "
            f"{FEATURE_FPS:g} fps ({FEATURE_FPS / ae.downsample:g} tokens/s): convert the data "
            "first (`rgd data import motionmillion` resamples to HumanML3D's 20 fps)"
        )
    student = random_modules(student_preset, seed=0, feature_dim=ae.feature_dim)[0]
    ej = Path(eval_json) if eval_json else Path(generator_run) / "eval" / RESULT_JSON
    guidance = gen.cfg.cfg_scale if cfg_scale is None else cfg_scale
    _check_eval_guidance(ej, guidance, gen.cfg.cfg_scale)
    training = {
        "student": PLACEHOLDER,
        "student_preset": student_preset,
        "generator_run": str(generator_run),
        "generator_step": st.get("step"),
        "generator_complete": st.get("complete"),
        "generator": st.get("train_config", {}),
        "autoencoder_run": st["autoencoder"].get("path"),
        "autoencoder_step": st["autoencoder"].get("step"),
        "evaluator_run": evaluator_run,
        "data_root": st.get("data_root"),
        "data_format": st.get("data_format"),
        # what a student trained on this artifact's latents records as never seen upstream
        "excluded_families": {
            "autoencoder": autoencoder_excluded(st),
            "generator": excluded_families(st),
        },  # fmt: skip
    }
    return export_artifact(
        out_dir, student, gen, ae, name=name or Path(out_dir).name, training_config=training,
        data_hash=st.get("data_hash", ""), metrics=generation_metrics(ej),
        generation={"cfg_scale": guidance},
    )  # fmt: skip


def _check_eval_guidance(eval_json: Path, guidance: float, run_default: float) -> None:
    """Metrics measured at one guidance must not be shipped with a generator sampling at
    another: the manifest would claim numbers the daemon does not reproduce."""
    from policies.export import ExportError

    if not eval_json.is_file():
        return
    measured = json.loads(eval_json.read_text()).get("config", {}).get("cfg_scale")
    measured = run_default if measured is None else measured
    if abs(measured - guidance) > 1e-9:
        raise ExportError(
            f"{eval_json} was measured at guidance {measured:g}; the artifact would sample at "
            f"{guidance:g}: pass --cfg-scale {measured:g}, or an --eval-json measured at "
            f"{guidance:g}"
        )
