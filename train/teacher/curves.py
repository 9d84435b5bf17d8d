"""Learning curves of teacher runs from their ``metrics.jsonl``.

python -m train.teacher.curves runs/NAME             # writes runs/NAME/curves.png, a table
python -m train.teacher.curves runs/A runs/B --out cmp.png   # runs overlaid, by name
python -m train.teacher.curves runs/A runs/B --x env-steps   # runs of other batch sizes
python -m train.teacher.curves runs/NAME --clips clips.png   # per held-out clip, per evaluation
python -m train.teacher.curves runs/NAME --evals-json e.json # every evaluation, small to keep
"""

from __future__ import annotations

import json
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
    ("curriculum/assist", "guide strength"),
    ("ppo/lr", "actor learning rate"),
    ("ppo/kl", "KL per mini-batch step"),
    ("perf/env_steps_per_s", "rollout env steps/s"),
)


def load_rows(run_dir: str | Path) -> list[dict]:
    p = Path(run_dir) / "metrics.jsonl"
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()]


X_AXES = {"iteration": ("iteration", "iteration"), "env-steps": ("perf/env_steps", "env steps")}


def series(rows: list[dict], key: str, x: str = "iteration") -> tuple[np.ndarray, np.ndarray]:
    """(x, value) of each row that logged ``key``; ``x`` is a key of ``X_AXES``."""
    xk = X_AXES[x][0]
    pts = [(r[xk], r[key]) for r in rows if r.get(key) is not None and r.get(xk) is not None]
    if not pts:
        return np.zeros(0), np.zeros(0)
    it, v = zip(*pts, strict=True)
    return np.array(it), np.array(v, dtype=float)


def smooth(v: np.ndarray, k: int = 25) -> np.ndarray:
    if len(v) < k:
        return v
    return np.convolve(v, np.ones(k) / k, mode="valid")


def plot(run_dirs: list[str | Path], out: str | Path | None = None, x: str = "iteration") -> Path:
    """The panels of each run (overlaid, labelled by folder name when there are several);
    written to ``out`` (default: the first run's ``curves.png``). ``x="env-steps"`` puts
    runs of other samples per iteration on one axis of samples."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 3, figsize=(14, 13))
    for n, run in enumerate(run_dirs):
        rows, color = load_rows(run), f"C{n}"
        for ax, (key, _title) in zip(axes.flat, PANELS, strict=True):
            it, v = series(rows, key, x)
            if key.startswith("eval/"):  # a few points
                ax.plot(it, v, "o-", lw=1.5, color=color, label=Path(run).name)
            elif len(v):
                ax.plot(it, v, alpha=0.25, lw=0.8, color=color)
                s = smooth(v)
                ax.plot(it[len(it) - len(s) :], s, lw=1.5, color=color, label=Path(run).name)
    for ax, (key, title) in zip(axes.flat, PANELS, strict=True):
        ax.set_title(title)
        ax.set_xlabel(X_AXES[x][1])
        ax.grid(alpha=0.3)
        if key == "ppo/lr":
            ax.set_yscale("log")
    if len(run_dirs) > 1:
        axes.flat[0].legend()
    fig.tight_layout()
    out = Path(out) if out is not None else Path(run_dirs[0]) / "curves.png"
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def eval_files(run_dir: str | Path) -> list[Path]:
    """The run's ``eval/eval_*.json`` in iteration order (refused if it evaluated nothing)."""
    files = sorted((Path(run_dir) / "eval").glob("eval_*.json"))
    if not files:
        raise FileNotFoundError(f"{run_dir}: no eval/eval_*.json (the run evaluated nothing)")
    return files


def eval_iteration(f: Path) -> int:
    return int(f.stem.split("_")[-1])


def clip_grid(run_dir: str | Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """From the run's ``eval/eval_*.json``: clip names, evaluated iterations and the (clips,
    evaluations) share of each clip tracked before it failed (1: success)."""
    files = eval_files(run_dir)
    evals = [json.loads(f.read_text())["clips"] for f in files]
    names = sorted({c["name"] for e in evals for c in e})
    grid = np.full((len(names), len(evals)), np.nan)
    for j, clips in enumerate(evals):
        for c in clips:
            done = c["frames"] if c["failed_at"] is None else c["failed_at"]
            grid[names.index(c["name"]), j] = done / max(c["frames"], 1)
    its = np.array([eval_iteration(f) for f in files])
    return names, its, grid


def eval_series(run_dir: str | Path) -> dict:
    """Every held-out evaluation of a run (headline numbers and the clips it tracked), small
    enough to commit: a later run can be compared with this one after its folder is gone."""
    rows, latency = [], None
    for f in eval_files(run_dir):
        d = json.loads(f.read_text())
        s, latency = d["summary"], d["latency_ms"]
        head = {k: round(s[k], 4) for k in ("success", "tracked", "e_mpkpe", "e_mpjpe")}
        done = [c["name"] for c in d["clips"] if c["success"]]
        rows.append({"iteration": eval_iteration(f), **head, "clips": s["clips"],
                     "succeeded": done})  # fmt: skip
    cfg = json.loads((Path(run_dir) / "config.json").read_text())
    return {"run": Path(run_dir).name, "seed": cfg.get("seed"), "latency_ms": latency,
            "evaluations": rows}  # fmt: skip


def plot_clips(run_dir: str | Path, out: str | Path) -> Path:
    """Heat map of ``clip_grid``: which held-out clips a run learnt, and when."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names, its, grid = clip_grid(run_dir)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.12 * len(its) + 3), 0.22 * len(names) + 1.5))
    im = ax.imshow(grid, aspect="auto", cmap="viridis", vmin=0.0, vmax=1.0, interpolation="none")
    ax.set_yticks(range(len(names)), names, fontsize=7)
    step = max(1, len(its) // 12)
    ax.set_xticks(range(0, len(its), step), [str(i) for i in its[::step]], fontsize=7)
    ax.set_xlabel("iteration")
    ax.set_title(f"{Path(run_dir).name}: share of each held-out clip tracked (1 = success)")
    fig.colorbar(im, ax=ax, fraction=0.03)
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return Path(out)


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
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="Run folders (with metrics.jsonl).")
    ap.add_argument("--out", help="Figure path (default: the first run's curves.png).")
    ap.add_argument("--clips", help="Also write the first run's per-clip heat map here.")
    ap.add_argument("--evals-json", help="Also write the first run's evaluations (JSON) here.")
    ap.add_argument("--x", choices=sorted(X_AXES), default="iteration",
                    help="x axis: iterations, or env steps (runs of other batches).")  # fmt: skip
    args = ap.parse_args()
    if args.evals_json:
        Path(args.evals_json).write_text(json.dumps(eval_series(args.runs[0]), indent=1) + "\n")
        print(f"evaluations: {args.evals_json}")
    if args.clips:
        print(f"clips: {plot_clips(args.runs[0], args.clips)}")
    for run in args.runs:
        print(f"{run}\n{table(load_rows(run))}")
    print(f"plot: {plot(args.runs, args.out, args.x)}")


if __name__ == "__main__":
    main()
