"""``rgd eval generation``: Guo et al.'s protocol for a generator run, with rgd's evaluator.

For each replication: one caption per test clip (drawn anew), its motion generated at the
clip's length, decoded by the generator's autoencoder, embedded by the evaluator; then
R-precision and MM-Dist in pools of 32, FID against a *disjoint* ground-truth split (so the
ground-truth row is a real floor, not zero), Diversity over 300 pairs and MultiModality.
Rows: ground truth, the autoencoder's reconstruction (the generator's ceiling) and the
generator; each metric as mean and 95% interval over replications. On rgd-synth it also
breaks the metrics down by family and scores the generalization set by nearest family
centroid of the evaluator's motion embeddings.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from train.language.config import EvalGenerationConfig
from train.language.data import Clip
from train.language.eval_context import (
    Ctx,
    Embedded,
    embed_motions,
    embed_texts,
    generate,
    gt_motions,
    load_context,
    reconstructions,
)
from train.language.families import family_breakdown, score_generalization
from train.language.metrics import diversity, fid, multimodality, r_precision
from train.language.report import RESULT_JSON, RESULT_MD, ROWS, goals, markdown, summarize

__all__ = ["markdown", "run_eval_generation"]


def _row_metrics(t_emb, m_emb, ref_emb, perm, rng, cfg) -> tuple[dict, np.ndarray]:
    top, mm, hits_p = r_precision(t_emb[perm], m_emb[perm], batch=min(cfg.r_batch, len(perm)))
    hits = np.empty_like(hits_p)
    hits[perm] = hits_p
    vals = {"r_precision_top1": top[0], "r_precision_top2": top[1], "r_precision_top3": top[2],
            "fid": fid(m_emb, ref_emb), "mm_dist": mm,
            "diversity": diversity(m_emb, cfg.diversity_pairs, rng)}  # fmt: skip
    return {k: float(v) for k, v in vals.items()}, hits


def _multimodality(ctx: Ctx, rng: np.random.Generator, rep: int) -> float | None:
    cfg = ctx.cfg
    if cfg.mm_texts <= 0:
        return None
    k = min(cfg.mm_texts, len(ctx.items))
    pick = rng.choice(len(ctx.items), k, replace=False)
    clips = [ctx.items[i] for i in pick]
    texts = [c.captions[0] for c in clips for _ in range(cfg.mm_repeats)]
    lengths = [ctx.tokens_of(c) for c in clips for _ in range(cfg.mm_repeats)]
    emb = embed_motions(ctx, generate(ctx, texts, lengths, (cfg.seed, rep, 7)))
    return multimodality(emb.reshape(k, cfg.mm_repeats, -1), cfg.mm_pairs, rng)


def replicate(ctx: Ctx, fixed: Embedded, rep: int) -> dict:
    cfg = ctx.cfg
    rng = np.random.default_rng([cfg.seed, rep])
    caps = [c.captions[int(rng.integers(len(c.captions)))] for c in ctx.items]
    t_emb = embed_texts(ctx, caps)
    lengths = [ctx.tokens_of(c) for c in ctx.items]
    g_emb = embed_motions(ctx, generate(ctx, caps, lengths, (cfg.seed, rep)))
    perm = rng.permutation(len(caps))
    out: dict = {"metrics": {}, "hits": {}, "dist": {}, "gen_emb": g_emb}
    for row, emb in zip(ROWS, (fixed.gt, fixed.rec, g_emb), strict=True):
        out["metrics"][row], out["hits"][row] = _row_metrics(t_emb, emb, fixed.ref, perm, rng, cfg)
        out["dist"][row] = np.linalg.norm(t_emb - emb, axis=1)
    out["metrics"]["generator"]["multimodality"] = _multimodality(ctx, rng, rep)
    return out


def render_gallery(ctx: Ctx, k: int, out_dir: Path) -> list[str]:
    from train.language.autoencoder import joints_of
    from train.language.render import render_pair

    by_fam: dict[str, Clip] = {}
    for c in ctx.items:
        by_fam.setdefault(c.family or c.name, c)
    clips = [by_fam[f] for f in sorted(by_fam)][:k]
    texts = [c.captions[0] for c in clips]
    gen = generate(ctx, texts, [ctx.tokens_of(c) for c in clips], (ctx.cfg.seed, 99))
    paths = []
    for i, (c, g) in enumerate(zip(clips, gen, strict=True)):
        a, b = joints_of(gt_motions(ctx, [c])[0]), joints_of(g)
        if a is None or b is None:
            break
        p = out_dir / "gallery" / f"{i:02d}_{c.family or c.name}.mp4"
        paths.append(str(render_pair(a, b, texts[i], p, fps=ctx.data.fps)))
    return paths


def run_eval_generation(cfg: EvalGenerationConfig, progress=None) -> dict:
    """Evaluate, write ``generation_eval.json`` and ``.md`` under the output folder."""
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    ctx = load_context(cfg)
    out_dir = Path(cfg.out or Path(cfg.generator) / "eval")
    gt = gt_motions(ctx, ctx.items)
    ref = gt_motions(ctx, ctx.reference)
    fixed = Embedded(embed_motions(ctx, gt), embed_motions(ctx, reconstructions(ctx, gt)),
                     embed_motions(ctx, ref), [c.family for c in ctx.items],
                     [c.family for c in ctx.reference])  # fmt: skip
    reps = []
    for r in range(cfg.replications):
        reps.append(replicate(ctx, fixed, r))
        if progress is not None:
            progress(r + 1, cfg.replications)
    result = {"generator_run": cfg.generator, "evaluator_run": cfg.evaluator,
              "data": str(ctx.data.root), "split": cfg.split, "clips": len(ctx.items),
              "reference_split": cfg.reference_split if ctx.data.splits.get(
                  cfg.reference_split) else "train", "replications": cfg.replications,
              "generator_step": ctx.gen_state.get("step"),
              "generator_complete": ctx.gen_state.get("complete"),
              **summarize(reps)}  # fmt: skip
    have_fam = all(f for f in fixed.families) and all(f for f in fixed.ref_families)
    result["families"] = family_breakdown(ctx, fixed, reps) if have_fam else {}
    result["generalization"] = score_generalization(ctx, fixed) if (
        cfg.generalization and have_fam) else None  # fmt: skip
    result["goals"] = goals(result)
    result["gallery"] = render_gallery(ctx, cfg.render, out_dir) if cfg.render else []
    result["perf"] = {"generate_samples_per_s": ctx.gen_count / max(ctx.gen_seconds, 1e-9),
                      "seconds": time.perf_counter() - t0}  # fmt: skip
    result["config"] = cfg.model_dump(mode="json")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / RESULT_JSON).write_text(json.dumps(result, indent=1, default=float) + "\n")
    (out_dir / RESULT_MD).write_text(markdown(result))
    result["out_dir"] = str(out_dir)
    return result
