"""The evaluation's report: means and 95% intervals over replications, the Markdown table
shaped like the paper's Table 1, and the issue's goals (reported, never asserted)."""

from __future__ import annotations

from collections import Counter

from train.language.metrics import mean_interval

ROWS = ("ground_truth", "reconstruction", "generator")
ROW_TITLES = {"ground_truth": "Ground Truth", "reconstruction": "AE reconstruction",
              "generator": "rgd generator"}  # fmt: skip
METRICS = ("r_precision_top1", "r_precision_top2", "r_precision_top3", "fid", "mm_dist",
           "diversity", "multimodality")  # fmt: skip
RESULT_JSON, RESULT_MD = "generation_eval.json", "generation_eval.md"


def summarize(reps: list[dict]) -> dict:
    out = {}
    for row in ROWS:
        vals = {m: [r["metrics"][row].get(m) for r in reps] for m in METRICS}
        vals = {m: v for m, v in vals.items() if all(x is not None for x in v)}
        res: dict = {"ci95": {}, "replications": vals}
        for m, v in vals.items():
            res[m], res["ci95"][m] = mean_interval(v)
        out[row] = res
    return out


def _cell(res: dict, m: str) -> str:
    return f"{res[m]:.3f}±{res['ci95'][m]:.3f}" if m in res else "-"


def markdown(result: dict) -> str:
    head = ("| Method | R Precision Top 1 ↑ | Top 2 ↑ | Top 3 ↑ | FID ↓ | MM Dist ↓ | "
            "Diversity → | MultiModality ↑ |")  # fmt: skip
    lines = [f"### Text-to-motion on {result['data']} ({result['split']}, {result['clips']} "
             f"clips, {result['replications']} replications, 95% intervals)", "", head,
             "|---" * 8 + "|"]  # fmt: skip
    for row in ROWS:
        r = result[row]
        lines.append(f"| {ROW_TITLES[row]} | " + " | ".join(_cell(r, m) for m in METRICS) + " |")
    fam = result.get("families") or {}
    if fam:
        lines += ["", "#### Per family (pooled over replications)", "",
                  "| family | clips | GT R@3 | gen R@3 | GT FID | gen FID | GT family acc | "
                  "gen family acc |", "|---" * 8 + "|"]  # fmt: skip
        for f, v in fam.items():
            g, q = v["ground_truth"], v["generator"]
            nan = float("nan")
            cells = [g["r_precision_top3"], q["r_precision_top3"], g.get("fid", nan),
                     q.get("fid", nan), g["family_accuracy"], q["family_accuracy"]]  # fmt: skip
            lines.append(f"| {f} | {v['clips']} | " + " | ".join(f"{c:.3f}" for c in cells) + " |")
    gz = result.get("generalization")
    if gz:
        lines += ["", f"#### Generalization set: family accuracy {gz['accuracy']:.3f} over "
                  f"{gz['prompts']} unseen prompts (ground truth clips: "
                  f"{gz['ground_truth_family_accuracy']:.3f}; the text encoder's nearest "
                  f"training caption: {gz.get('nearest_caption_accuracy', float('nan')):.3f})",
                  "", "| category | prompts | accuracy | nearest caption |",
                  "|---|---|---|---|"]  # fmt: skip
        lines += [f"| {c} | {v['prompts']} | {v['accuracy']:.3f} | "
                  f"{v.get('nearest_caption', float('nan')):.3f} |"
                  for c, v in gz["by_category"].items()]  # fmt: skip
        lines += _missed_prompts(gz["items"])
    return "\n".join(lines) + "\n"


def _missed_prompts(items: list[dict]) -> list[str]:
    """Prompts of the generalization set with a wrong sample: what a user would type, what it
    should make, what it made (the evaluator's family of each sample)."""
    missed = [it for it in items if it["accuracy"] < 1.0]
    if not missed:
        return []
    lines = ["", f"Missed prompts ({len(missed)}; families of the samples as the evaluator "
             "reads them):", "", "| prompt | category | wanted | generated | nearest caption |",
             "|---|---|---|---|---|"]  # fmt: skip
    for it in sorted(missed, key=lambda it: (it["category"], it["accuracy"], it["text"])):
        made = ", ".join(f"{f} ×{n}" for f, n in Counter(it["predicted"]).most_common())
        lines.append(
            f"| {it['text']} | {it['category']} | {it['family']} | {made} | "
            f"{it.get('nearest_caption_family', '-')} |"
        )
    return lines


def goals(result: dict) -> dict:
    """The issue's goals, reported (never asserted)."""
    gt, g = result["ground_truth"], result["generator"]
    r3 = g["r_precision_top3"] / max(gt["r_precision_top3"], 1e-9)
    fr = g["fid"] / max(gt["fid"], 1e-9)
    out = {"r3_ratio": r3, "r3_goal_met": r3 >= 0.95, "fid_ratio": fr, "fid_goal_met": fr <= 2.0}
    if result.get("generalization"):
        acc = result["generalization"]["accuracy"]
        out |= {"generalization_accuracy": acc, "generalization_goal_met": acc >= 0.8}
    return out
