"""``rgd train all-language``: autoencoder -> generator -> evaluator -> evaluation -> artifact.

Each stage is its own run folder under ``OUT`` (``autoencoder/``, ``generator/``,
``evaluator/``, ``artifact/``), made from that stage's preset, so any stage can later be
resumed or redone alone with its own command. ``resume`` continues every stage that has a
checkpoint (a finished one is left as it is).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rgd.config import preset
from train.language.config import AllLanguageConfig
from train.language.dist import init_distributed

StageProgress = Callable[[str], object]  # stage name -> progress callback (or None)


def stage_configs(cfg: AllLanguageConfig) -> dict:
    """The resolved configs of the stages (what each stage's run folder will record)."""
    out = Path(cfg.out)
    common = {"data": cfg.data, "seed": cfg.seed, "threads": cfg.threads}
    held = {"exclude_families": cfg.exclude_families}
    ae = preset("train.autoencoder", cfg.preset, out=str(out / "autoencoder"), **common, **held)
    gen = preset("train.generator", cfg.preset, out=str(out / "generator"),
                 autoencoder=str(out / "autoencoder"), **common, **held)  # fmt: skip
    ev = preset("train.evaluator", cfg.preset, out=str(out / "evaluator"), **common)
    over = {"generator": str(out / "generator"), "evaluator": str(out / "evaluator"),
            "data": cfg.data, "seed": cfg.seed, "render": cfg.render,
            "threads": max(cfg.threads, 2)}  # fmt: skip
    if cfg.replications is not None:
        over["replications"] = cfg.replications
    evcfg = preset("eval.generation", cfg.preset, **over)
    return {"autoencoder": ae, "generator": gen, "evaluator": ev, "eval": evcfg}


def run_all_language(
    cfg: AllLanguageConfig, resume: bool = False, progress: StageProgress | None = None
) -> dict:
    """Run the chain; returns each stage's summary and the artifact path."""
    from train.language.autoencoder import run_train_autoencoder
    from train.language.evaluator import run_train_evaluator
    from train.language.export import run_export_language
    from train.language.generation_eval import run_eval_generation
    from train.language.generator import run_train_generator

    info = init_distributed("auto")
    stages = stage_configs(cfg)
    cb = progress or (lambda _s: None)
    out: dict = {}
    trainers = {"autoencoder": run_train_autoencoder, "generator": run_train_generator,
                "evaluator": run_train_evaluator}  # fmt: skip
    for name, fn in trainers.items():
        out[name] = fn(stages[name], resume=resume, progress=cb(name))
    if info.main:  # evaluation and export are single-process
        ev = run_eval_generation(stages["eval"], progress=cb("eval"))
        out["eval"] = {k: ev[k] for k in ("out_dir", "goals", "perf")}
        art = run_export_language(
            stages["generator"].out, Path(cfg.out) / "artifact", name=f"lang-{cfg.preset}",
            student_preset="quick" if cfg.preset == "quick" else "default",
            evaluator_run=stages["evaluator"].out,
        )  # fmt: skip
        out["artifact"] = str(art)
    return out
