"""Per-family metrics and the generalization set, by nearest family centroid of the
evaluator's motion embeddings (centroids of the reference split's ground truth)."""

from __future__ import annotations

import numpy as np
import torch

from train.language.eval_context import Ctx, Embedded, embed_motions, generate
from train.language.generalization import PROMPTS, check_unseen, usable
from train.language.metrics import fid, nearest_centroid

MIN_SECONDS = 2.0  # HumanML3D's shortest clip


def centroids(emb: np.ndarray, fams: list[str | None]) -> tuple[list[str], np.ndarray]:
    names = sorted({f for f in fams if f})
    arr = np.asarray(fams, dtype=object)
    return names, np.stack([emb[arr == f].mean(0) for f in names])


def family_breakdown(ctx: Ctx, fixed: Embedded, reps: list[dict]) -> dict:
    names, cents = centroids(fixed.ref, fixed.ref_families)
    fam = np.asarray(fixed.families, dtype=object)
    ref_fam = np.asarray(fixed.ref_families, dtype=object)
    gen_all = np.concatenate([r["gen_emb"] for r in reps])
    fam_all = np.concatenate([fam] * len(reps))
    out = {}
    for f in names:
        sel = fam == f
        if not sel.any():
            continue
        row: dict = {"clips": int(sel.sum())}
        getters = {"ground_truth": lambda r: fixed.gt, "generator": lambda r: r["gen_emb"]}
        for name, emb_of in getters.items():
            hits = np.concatenate([r["hits"][name][sel] for r in reps])
            pred = np.concatenate([nearest_centroid(emb_of(r)[sel], cents) for r in reps])
            row[name] = {
                "r_precision_top1": float(np.nanmean(hits[:, 0])),
                "r_precision_top3": float(np.nanmean(hits[:, 2])),
                "mm_dist": float(np.mean(np.concatenate([r["dist"][name][sel] for r in reps]))),
                "family_accuracy": float(np.mean([names[p] == f for p in pred])),
            }
        ref = fixed.ref[ref_fam == f]
        if len(ref) > 1 and sel.sum() > 1:
            row["ground_truth"]["fid"] = fid(fixed.gt[sel], ref)
            row["generator"]["fid"] = fid(gen_all[fam_all == f], ref)
        out[f] = row
    return out


def score_generalization(ctx: Ctx, fixed: Embedded) -> dict | None:
    names, cents = centroids(fixed.ref, fixed.ref_families)
    prompts = usable(PROMPTS, set(names))
    if not prompts:
        return None
    train_caps = [t for c in ctx.data.splits.get("train", []) for t in c.captions]
    texts = [p.text for p in prompts]
    with torch.no_grad():
        pooled = ctx.bank.pooled[ctx.bank.ids(texts)].to(ctx.device)
        # the generator's own length head (as the daemon without a duration), kept within
        # the dataset's clip lengths (2 s .. what the evaluator reads)
        cap = min(ctx.gen.max_tokens, ctx.ev.cfg.max_frames // ctx.ae.downsample)
        lo = min(cap, int(MIN_SECONDS * ctx.data.fps) // ctx.ae.downsample)
        lengths = ctx.gen.predict_length(pooled).clamp(lo, cap).tolist()
    preds = []
    for s in range(ctx.cfg.generalization_samples):
        emb = embed_motions(ctx, generate(ctx, texts, lengths, (ctx.cfg.seed, 10_000 + s)))
        preds.append([names[i] for i in nearest_centroid(emb, cents)])
    items = [{"text": p.text, "family": p.family, "category": p.category,
              "tokens": int(lengths[i]), "predicted": [pr[i] for pr in preds]}
             for i, p in enumerate(prompts)]  # fmt: skip
    for it in items:
        it["accuracy"] = float(np.mean([q == it["family"] for q in it["predicted"]]))
    by_cat = {}
    for cat in dict.fromkeys(p.category for p in prompts):
        sel = [it["accuracy"] for it in items if it["category"] == cat]
        by_cat[cat] = {"prompts": len(sel), "accuracy": float(np.mean(sel))}
    nn = encoder_retrieval(prompts, ctx.data.splits.get("train", []), ctx.bank)
    for it, hit in zip(items, nn["hits"], strict=True):
        it["nearest_caption_family"] = hit
    for cat in by_cat:  # NaN where no training caption has a family
        by_cat[cat]["nearest_caption"] = nn["by_category"].get(cat, float("nan"))
    gt_pred = nearest_centroid(fixed.gt, cents)
    gt_acc = float(np.mean([names[p] == f for p, f in zip(gt_pred, fixed.families, strict=True)]))
    return {
        "prompts": len(items),
        "samples_per_prompt": ctx.cfg.generalization_samples,
        "accuracy": float(np.mean([it["accuracy"] for it in items])),
        "by_category": by_cat,
        "ground_truth_family_accuracy": gt_acc,
        "leaked_into_training": check_unseen(prompts, train_caps),
        "method": "nearest family centroid (evaluator motion embeddings of the reference split)",
        "nearest_caption_accuracy": nn["accuracy"],
        "nearest_caption_method": "the family of the training caption nearest to the prompt "
        "in the frozen text encoder's pooled embedding (cosine): what the sentence encoder "
        "alone separates, with no generator",
        "items": items,
    }


def encoder_retrieval(prompts, train_clips, bank) -> dict:
    """The family of each prompt's nearest training caption in the pooled text embedding:
    the reference the generator's accuracy is read against (the generator sees only that
    embedding, so a prompt the encoder puts among another family's captions is lost before
    generation)."""
    from train.language.text import encode_texts

    fam_of: dict[str, str] = {}
    for c in train_clips:
        for t in c.captions:
            if c.family:
                fam_of.setdefault(t, c.family)
    caps = list(fam_of)
    if not caps:
        return {"accuracy": float("nan"), "by_category": {}, "hits": [None] * len(prompts)}
    ref = encode_texts(caps, with_tokens=False).pooled
    q = bank.pooled[bank.ids([p.text for p in prompts])]
    best = torch.nn.functional.normalize(q, dim=1) @ torch.nn.functional.normalize(ref, dim=1).T
    hits = [fam_of[caps[j]] for j in best.argmax(1).tolist()]
    ok = [h == p.family for h, p in zip(hits, prompts, strict=True)]
    by_cat = {c: float(np.mean([k for k, p in zip(ok, prompts, strict=True) if p.category == c]))
              for c in dict.fromkeys(p.category for p in prompts)}  # fmt: skip
    return {"accuracy": float(np.mean(ok)), "by_category": by_cat, "hits": hits}
