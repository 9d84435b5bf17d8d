"""Classifier-free guidance vs the generation metrics: one `rgd eval generation` per scale.

    python bench/guidance_sweep.py --generator runs/lang/gen_xattn --evaluator runs/lang/evaluator \
        --scales 1,1.5,2,2.5,3 --replications 5 --plot docs/generator_guidance.png

Each scale's evaluation is written to GENERATOR/eval_cfg<scale>/ and reused when it is already
there with the same settings (so a sweep can be stopped and extended). Prints R@3, FID,
MultiModality and generalization accuracy per scale, and plots FID and R@3 against guidance.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import train.language.config  # noqa: F401  (registers the presets)
from rgd.config import preset
from train.language.generation_eval import run_eval_generation
from train.language.report import RESULT_JSON

# settings that do not change what an evaluation measures; every other one must match
FREE = ("out", "threads", "render", "replications", "cfg_scale")


def evaluate(a: argparse.Namespace, scale: float) -> dict:
    out = Path(a.generator) / f"eval_cfg{scale:g}"
    cfg = preset("eval.generation", "default", generator=a.generator, evaluator=a.evaluator,
                 replications=a.replications, mm_texts=a.mm_texts, cfg_scale=scale,
                 threads=a.threads, out=str(out))  # fmt: skip
    for d in (out, Path(a.generator) / "eval"):  # a finished evaluation at this scale
        if (d / RESULT_JSON).is_file():
            old = json.loads((d / RESULT_JSON).read_text())
            if _same(old["config"], cfg.model_dump(mode="json"), _trained_scale(a.generator)):
                return old
    return run_eval_generation(cfg)


def _trained_scale(generator: str) -> float:
    """The run's own guidance (what an evaluation without --cfg-scale used)."""
    return json.loads((Path(generator) / "config.json").read_text())["net"]["cfg_scale"]


def _same(old: dict, want: dict, default_scale: float) -> bool:
    scale = default_scale if old.get("cfg_scale") is None else old["cfg_scale"]
    return (
        all(old.get(k) == v for k, v in want.items() if k not in FREE)
        and old["replications"] >= want["replications"]
        and scale == want["cfg_scale"]
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generator", required=True)
    ap.add_argument("--evaluator", required=True)
    ap.add_argument("--scales", default="1,1.5,2,2.5,3")
    ap.add_argument("--replications", type=int, default=5)
    ap.add_argument("--mm-texts", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--plot", default=None, help="PNG of FID and R@3 against guidance")
    ap.add_argument("--json", dest="json_out", default=None)
    a = ap.parse_args()
    rows = []
    for s in [float(x) for x in a.scales.split(",")]:
        r = evaluate(a, s)
        g = r["generator"]
        rows.append({"cfg_scale": s, "r_precision_top3": g["r_precision_top3"], "fid": g["fid"],
                     "fid_ci95": g["ci95"]["fid"], "multimodality": g.get("multimodality"),
                     "generalization": r["generalization"]["accuracy"],
                     "gt_r_precision_top3": r["ground_truth"]["r_precision_top3"],
                     "gt_fid": r["ground_truth"]["fid"]})  # fmt: skip
        print(json.dumps(rows[-1]))
    if a.json_out:
        Path(a.json_out).write_text(json.dumps(rows, indent=2))
    if a.plot:
        plot(rows, Path(a.plot), a.generator)


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = [r["cfg_scale"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.errorbar(s, [r["fid"] for r in rows], [r["fid_ci95"] for r in rows], marker="o",
                color="C0", label="FID")  # fmt: skip
    ax.axhline(2 * rows[0]["gt_fid"], color="C0", ls=":", label="goal: 2 x GT floor")
    ax.set_xlabel("classifier-free guidance")
    ax.set_ylabel("FID (lower is better)", color="C0")
    ax2 = ax.twinx()
    ax2.plot(s, [r["r_precision_top3"] for r in rows], marker="s", color="C1", label="R@3")
    ax2.axhline(0.95 * rows[0]["gt_r_precision_top3"], color="C1", ls=":", label="goal: 0.95 x GT")
    ax2.set_ylabel("R-precision top 3", color="C1")
    ax.set_ylim(0, 1.1 * max(r["fid"] for r in rows))  # the two goal lines apart
    ax2.set_ylim(0.95 * rows[0]["gt_r_precision_top3"] - 0.02, 1.0)
    fig.legend(loc="upper center", ncol=4, fontsize=7)
    ax.set_title(Path(title).name, fontsize=8, loc="left")
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
