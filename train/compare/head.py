"""The generator's diffusion head, MLP vs DiT (the paper's Table 5), trained and measured here.

Two generator runs identical but for ``net.head_kind`` (the DiT with ``dit_depth`` blocks),
on one autoencoder, evaluated by one evaluator with ``rgd eval generation``'s metrics. With
``language_run`` (a ``rgd train all-language`` folder) they reuse its autoencoder, its
evaluator and its generator's config, each trained for ``steps``; in quick mode a tiny
rgd-synth library, a quick autoencoder and a quick evaluator are made first.
"""

from __future__ import annotations

import time
from pathlib import Path

from rgd.config import preset
from train.compare.common import md_table
from train.compare.config import EvalAblationsConfig

HEADS = ("mlp", "dit")
QUICK_FAMILIES = ("wave_right", "squat", "jump_in_place", "walk_forward")
METRICS = ("r_precision_top1", "r_precision_top3", "fid", "mm_dist", "diversity")


def _quick_language(work: Path, cfg: EvalAblationsConfig, echo) -> tuple[Path, Path, Path]:
    """(dataset, autoencoder run, evaluator run) made here at quick size."""
    import train.language.config  # noqa: F401  (registers the presets)
    from train.data.synth import build_library
    from train.data.synth.config import SynthConfig
    from train.language.autoencoder import run_train_autoencoder
    from train.language.evaluator import run_train_evaluator

    data = work / "lang_data" / "humanml3d"
    if not (data / "test.txt").is_file():
        echo("head: a tiny rgd-synth library ...")
        build_library(data, SynthConfig(clips_per_family=3, families=QUICK_FAMILIES, workers=1))
    runs = {}
    for kind, fn in (("autoencoder", run_train_autoencoder), ("evaluator", run_train_evaluator)):
        out = work / f"head_{kind}"
        if not (out / "model.pt").is_file():
            echo(f"head: a quick {kind} ...")
            fn(preset(f"train.{kind}", "quick", data=str(data), out=str(out), seed=cfg.seed,
                      steps=cfg.head_steps, warmup_steps=1, val_every=0))  # fmt: skip
        runs[kind] = out
    return data, runs["autoencoder"], runs["evaluator"]


def _generator_config(kind: str, base, out: Path, cfg: EvalAblationsConfig, **paths):
    d = base.model_dump()
    d["net"]["head_kind"] = kind
    if kind == "dit":
        d["net"]["head_depth"] = cfg.dit_depth
    d.update(out=str(out), steps=cfg.head_steps, seed=cfg.seed,
             warmup_steps=min(d["warmup_steps"], max(1, cfg.head_steps // 10)),
             checkpoint_every=cfg.head_steps, val_every=0, **paths)  # fmt: skip
    return type(base).model_validate(d)


def head_comparison(cfg: EvalAblationsConfig, work: Path, echo) -> dict:
    """Train one generator per head kind and evaluate both; the rows of Table 5."""
    import train.language.config  # noqa: F401
    from train.language.config import GeneratorTrainConfig
    from train.language.generation_eval import run_eval_generation
    from train.language.generator import run_train_generator

    if cfg.language_run:
        run = Path(cfg.language_run)
        base = GeneratorTrainConfig.load(run / "generator" / "config.json")
        data, ae, ev = Path(base.data), run / "autoencoder", run / "evaluator"
    else:
        data, ae, ev = _quick_language(work, cfg, echo)
        base = preset("train.generator", "quick")
    rows = {}
    for kind in HEADS:
        out = work / f"generator_{kind}"
        gcfg = _generator_config(kind, base, out, cfg, data=str(data), autoencoder=str(ae),
                                 threads=cfg.head_threads)  # fmt: skip
        echo(f"head {kind}: training the generator ({cfg.head_steps} steps) ...")
        t0 = time.monotonic()
        tr = run_train_generator(gcfg)
        wall = time.monotonic() - t0
        echo(f"head {kind}: evaluating ({cfg.head_replications} replications) ...")
        ecfg = preset("eval.generation", "default" if cfg.language_run else "quick",
                      generator=str(out),
                      evaluator=str(ev), replications=cfg.head_replications,
                      threads=cfg.head_threads, generalization=False, seed=cfg.seed)  # fmt: skip
        res = run_eval_generation(ecfg)
        rows[kind] = _row(kind, gcfg, tr, wall, res)
    gt = res["ground_truth"]
    return {"rows": rows, "ground_truth": {k: gt.get(k) for k in METRICS},
            "data": str(data), "autoencoder": str(ae), "evaluator": str(ev),
            "steps": cfg.head_steps, "replications": cfg.head_replications}  # fmt: skip


def _row(kind: str, gcfg, train_res: dict, wall: float, res: dict) -> dict:
    import torch

    from train.language.models import load_generator

    gen, _, _ = load_generator(gcfg.out)
    g = res["generator"]
    return {
        "head": kind, "depth": gcfg.net.head_depth, "width": gcfg.net.head_width,
        "patches": gcfg.net.head_patches if kind == "dit" else None,
        "head_params": sum(p.numel() for p in gen.head.parameters()),
        "train_wall_s": round(wall, 1), "steps": train_res["step"],
        "train_samples_per_s": (train_res.get("last") or {}).get("perf/train_samples_per_s"),
        "generate_samples_per_s": res["perf"]["generate_samples_per_s"],
        **{k: g.get(k) for k in METRICS}, "ci95": {k: g["ci95"].get(k) for k in METRICS},
        "threads": torch.get_num_threads(),
    }  # fmt: skip


def head_markdown(head: dict) -> str:
    """Table 5's rows (or why it did not run)."""
    if "not_run" in head:
        return md_table(["Head", "Result"], [["MLP / DiT", head["not_run"]]])
    names = {"mlp": "MLP (residual AdaLN)", "dit": "DiT (AdaLN-Zero, patches)"}
    gt = head["ground_truth"]
    rows = [["Ground truth", "", "", "", gt["r_precision_top1"], gt["r_precision_top3"],
             gt["fid"], gt["mm_dist"], gt["diversity"], "", ""]]  # fmt: skip
    for k, r in head["rows"].items():
        shape = f"{r['depth']} x {r['width']}"
        if r.get("patches"):
            shape += f", {r['patches']} patches"
        rows.append([names[k], shape, r["head_params"], r["steps"],
                     r["r_precision_top1"], r["r_precision_top3"], r["fid"], r["mm_dist"],
                     r["diversity"], r["train_wall_s"], r["generate_samples_per_s"]])  # fmt: skip
    return md_table(["Head", "Blocks x width", "Head params", "Steps", "R@1 ↑", "R@3 ↑",
                     "FID ↓", "MM-Dist ↓", "Diversity", "Train wall [s]",
                     "Sampling [motions/s]"], rows)  # fmt: skip
