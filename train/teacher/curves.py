"""Learning curves of a teacher run from its ``metrics.jsonl``.

python -m train.teacher.curves runs/NAME      # writes runs/NAME/curves.png, prints a table
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

PANELS = (
    ("episode/return", "episode return"),
    ("episode/length_s", "episode length [s]"),
    ("episode/fail_rate", "failures per episode"),
    ("curriculum/threshold_m", "termination threshold [m]"),
    ("eval/success", "held-out success"),
    ("eval/e_mpkpe", "held-out E_mpkpe [m]"),
    ("reward/keypoint_pos", "key-point reward (unweighted)"),
    ("reward/joint_pos", "joint reward (unweighted)"),
    ("perf/env_steps_per_s", "rollout env steps/s"),
)


def load_rows(run_dir: str | Path) -> list[dict]:
    p = Path(run_dir) / "metrics.jsonl"
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()]


def series(rows: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    pts = [(r["iteration"], r[key]) for r in rows if r.get(key) is not None]
    if not pts:
        return np.zeros(0), np.zeros(0)
    it, v = zip(*pts, strict=True)
    return np.array(it), np.array(v, dtype=float)


def smooth(v: np.ndarray, k: int = 25) -> np.ndarray:
    if len(v) < k:
        return v
    return np.convolve(v, np.ones(k) / k, mode="valid")


def plot(run_dir: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = load_rows(run_dir)
    fig, axes = plt.subplots(3, 3, figsize=(14, 10))
    for ax, (key, title) in zip(axes.flat, PANELS, strict=True):
        it, v = series(rows, key)
        if 0 < len(v) < 30:  # evaluations: a few points
            ax.plot(it, v, "o-", lw=1.5)
        elif len(v):
            ax.plot(it, v, alpha=0.3, lw=0.8)
            s = smooth(v)
            ax.plot(it[len(it) - len(s) :], s, lw=1.5)
        ax.set_title(title)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(run_dir) / "curves.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def table(rows: list[dict], every: int = 100) -> str:
    """Windowed means (``every`` iterations) of the headline numbers."""
    keys = ("episode/return", "episode/length_s", "episode/fail_rate", "curriculum/threshold_m",
            "reward/keypoint_pos", "reward/feet_pos", "perf/env_steps_per_s")  # fmt: skip
    lines = ["iters | " + " | ".join(k.split("/")[-1] for k in keys) + " | eval success | E_mpkpe"]
    last = rows[-1]["iteration"] if rows else 0
    for lo in range(0, last, every):
        win = [r for r in rows if lo < r["iteration"] <= lo + every]
        cells = []
        for k in keys:
            v = [r[k] for r in win if r.get(k) is not None]
            cells.append(f"{np.mean(v):.3g}" if v else "-")
        ev = [r for r in win if "eval/success" in r]
        e = f"{ev[-1]['eval/success']:.2f} | {ev[-1]['eval/e_mpkpe']:.3f}" if ev else "- | -"
        lines.append(f"{lo + 1}-{lo + len(win)} | " + " | ".join(cells) + f" | {e}")
    return "\n".join(lines)


def main() -> None:
    run = sys.argv[1]
    print(table(load_rows(run)))
    print(f"plot: {plot(run)}")


if __name__ == "__main__":
    main()
