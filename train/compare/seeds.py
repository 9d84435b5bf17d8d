"""Students of one kind trained at several seeds, compared as groups.

A single training seed moves a student here by up to four of 32 clips, more than the gap
between the kinds, so one diffusion/MLP pair cannot rank them. Given one artifact per seed,
``rgd eval ablations`` reports each seed, the mean and spread over seeds, and an exact
permutation test over the seed labels (``scipy.stats.permutation_test``): how often a split
of the same seeds into two groups gives a difference as large as the one measured."""

from __future__ import annotations

import numpy as np

METRICS = ("success", "e_mpjpe", "e_mpkpe", "action_jerk")


def _present(rows: list[dict], key: str) -> list:
    return [r[key] for r in rows if r.get(key) is not None]


def mean_over(rows: list[dict], key: str) -> float | None:
    """The mean of ``key`` over the rows that have it (None: none has)."""
    v = _present(rows, key)
    return float(np.mean(v)) if v else None


def _std_over(rows: list[dict], key: str) -> float | None:
    v = _present(rows, key)
    return float(np.std(v, ddof=1)) if len(v) > 1 else None


def over_seeds(rows: list[dict]) -> dict:
    """The mean and the sample std over ``rows`` (one result per seed) of each metric."""
    out: dict = {"clips": rows[0].get("clips"), "seeds": len(rows)}
    for k in METRICS:
        out[k] = mean_over(rows, k)
        out[f"{k}_std"] = _std_over(rows, k)
    return out


def merged_clips(per_seed: list[list[dict]]) -> list[dict]:
    """One row per clip: the share of seeds that passed it, the mean share of it tracked
    and the mean errors."""
    out = []
    for rows in zip(*per_seed, strict=True):
        names = {r["name"] for r in rows}
        if len(names) != 1:
            raise ValueError(f"the seeds tracked other clips: {sorted(names)}")
        out.append({
            "name": rows[0]["name"], "family": rows[0]["family"],
            "success": float(np.mean([bool(r["success"]) for r in rows])),
            "tracked": mean_over(rows, "tracked"),
            "e_mpjpe": mean_over(rows, "e_mpjpe"),
            "e_mpkpe": mean_over(rows, "e_mpkpe"),
        })  # fmt: skip
    return out


def permutation_p(a: list[float], b: list[float]) -> float | None:
    """Two-sided p of mean(a) - mean(b) under exchangeable seed labels: exact up to
    100 000 splits (up to 9 seeds a kind), else that many random ones at a fixed seed; None
    when either group has fewer than two seeds."""
    if len(a) < 2 or len(b) < 2:
        return None
    from scipy.stats import permutation_test

    def diff(x, y, axis):
        return np.mean(x, axis=axis) - np.mean(y, axis=axis)

    res = permutation_test((np.asarray(a, float), np.asarray(b, float)), diff,
                           permutation_type="independent", alternative="two-sided",
                           n_resamples=100_000, vectorized=True, rng=0)  # fmt: skip
    return float(res.pvalue)


def kind_difference(groups: dict[str, list[dict]], first: str, second: str) -> dict:
    """``first`` - ``second`` in each metric's mean over seeds, with its permutation p."""
    out: dict = {"of": f"{first} - {second}"}
    for k in METRICS:
        a = [r[k] for r in groups[first] if r.get(k) is not None]
        b = [r[k] for r in groups[second] if r.get(k) is not None]
        out[k] = float(np.mean(a) - np.mean(b)) if a and b else None
        out[f"{k}_p"] = permutation_p(a, b)
    return out


def family_shares(per_seed: list[list[dict]]) -> dict[str, float]:
    """Per family: the share of (seed, clip) pairs tracked."""
    hits: dict[str, list[bool]] = {}
    for rows in per_seed:
        for r in rows:
            hits.setdefault(r["family"], []).append(bool(r["success"]))
    return {f: float(np.mean(v)) for f, v in sorted(hits.items())}
