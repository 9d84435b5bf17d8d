"""Learning curves of language runs (from their ``train_log.jsonl``), as one PNG and a short
text table of the curve at a few steps.

    python bench/train_language_curves.py runs/lang_default/{autoencoder,evaluator,generator}
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

KEYS = {
    "autoencoder": ("train/loss", "val/loss", "val/joint_err_m"),
    "generator": ("train/loss", "val/loss", "val/length_abs_err_tokens"),
    "evaluator": ("train/loss", "val/r_precision_top3", "val/mm_dist"),
}


def rows(run: Path) -> list[dict]:
    by_step: dict[tuple[int, str], dict] = {}
    for line in (run / "train_log.jsonl").read_text().splitlines():
        r = json.loads(line)
        kind = "val" if any(k.startswith("val/") for k in r) else "train"
        by_step[(r["step"], kind)] = r  # a resumed run may repeat rows: keep the last
    return [by_step[k] for k in sorted(by_step)]


def series(rs: list[dict], key: str) -> tuple[list[int], list[float]]:
    pts = [(r["step"], r[key]) for r in rs if key in r]
    return [p[0] for p in pts], [p[1] for p in pts]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="PNG (default: next to the runs)")
    a = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(a.runs), 3, figsize=(13, 3.2 * len(a.runs)), squeeze=False)
    for i, run in enumerate(a.runs):
        keys = KEYS.get(run.name, ("train/loss",))
        rs = rows(run)
        for j, key in enumerate(keys):
            x, y = series(rs, key)
            axes[i, j].plot(x, y)
            axes[i, j].set_title(f"{run.name}: {key}", fontsize=9)
            axes[i, j].set_xlabel("step")
            pick = [k for k in range(len(x)) if k % max(1, len(x) // 6) == 0 or k == len(x) - 1]
            pts = "  ".join(f"{x[k]}:{y[k]:.4f}" for k in pick) or "(no rows yet)"
            print(f"{run.name:12s} {key:28s} {pts}")
    fig.tight_layout()
    out = a.out or a.runs[0].parent / "learning_curves.png"
    fig.savefig(out, dpi=80)
    print(f"written: {out}")


if __name__ == "__main__":
    main()
