"""The text-to-motion metrics of Guo et al. (and the paper's Table 1), on embeddings.

All functions take numpy arrays of evaluator embeddings (rows = samples) and return floats,
so they can be checked by hand on small fixed inputs:

* ``r_precision``: texts and their motions in pools of ``batch`` (32); for each text, rank
  the pool's motions by Euclidean distance; top-k = share of texts whose own motion is among
  the k nearest. MM-Dist: mean distance between a text and its own motion. The last
  incomplete pool is dropped, as in Guo et al.'s loaders (``drop_last``).
* ``fid``: Frechet distance between Gaussians fitted to two embedding sets.
* ``diversity``: mean distance between ``pairs`` random pairs of motions.
* ``multimodality``: per text, mean distance between pairs of motions generated from it.
* ``mean_interval``: mean and 95% half-width ``1.96 std / sqrt(R)`` over replications.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg


def distance_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances [len(a), len(b)]."""
    d2 = (a**2).sum(1)[:, None] + (b**2).sum(1)[None] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


def r_precision(
    text: np.ndarray, motion: np.ndarray, batch: int = 32, top_k: int = 3
) -> tuple[np.ndarray, float, np.ndarray]:
    """(top-1..k accuracy [k], MM-Dist, per-sample top-k hits [n, k] (NaN in dropped rows))."""
    n = (len(text) // batch) * batch
    if n == 0:
        raise ValueError(f"{len(text)} samples: need at least one pool of {batch}")
    hits = np.full((len(text), top_k), np.nan)
    mm = 0.0
    for s in range(0, n, batch):
        d = distance_matrix(text[s : s + batch], motion[s : s + batch])
        rank = (d < np.diag(d)[:, None]).sum(1)  # motions strictly nearer than the true one
        hits[s : s + batch] = rank[:, None] < np.arange(1, top_k + 1)[None]
        mm += float(np.trace(d))
    return np.nanmean(hits[:n], axis=0), mm / n, hits


def gaussian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return x.mean(0), np.cov(x, rowvar=False)


def frechet_distance(mu1: np.ndarray, s1: np.ndarray, mu2: np.ndarray, s2: np.ndarray) -> float:
    """||mu1 - mu2||^2 + Tr(S1 + S2 - 2 sqrt(S1 S2)), with the usual offset when the product
    is singular."""
    diff = mu1 - mu2
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.isfinite(covmean).all():
        off = np.eye(len(s1)) * 1e-6
        covmean = linalg.sqrtm((s1 + off) @ (s2 + off))
    covmean = np.real(covmean)
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))


def fid(a: np.ndarray, b: np.ndarray) -> float:
    return frechet_distance(*gaussian(a), *gaussian(b))


def diversity(motion: np.ndarray, pairs: int, rng: np.random.Generator) -> float:
    """Mean distance of ``pairs`` pairs drawn as two index sets without replacement."""
    k = min(pairs, len(motion))
    i = rng.choice(len(motion), k, replace=False)
    j = rng.choice(len(motion), k, replace=False)
    return float(np.linalg.norm(motion[i] - motion[j], axis=1).mean())


def multimodality(motion: np.ndarray, pairs: int, rng: np.random.Generator) -> float:
    """``motion`` [texts, repeats, E]: mean distance of ``pairs`` pairs per text."""
    r = motion.shape[1]
    k = min(pairs, r)
    i = rng.choice(r, k, replace=False)
    j = rng.choice(r, k, replace=False)
    return float(np.linalg.norm(motion[:, i] - motion[:, j], axis=-1).mean())


def mean_interval(values: list[float] | np.ndarray) -> tuple[float, float]:
    """(mean, 95% half-width) over replications (Guo et al.: 1.96 std / sqrt(R), std ddof 0)."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.mean()), float(1.96 * v.std() / np.sqrt(len(v)))


def nearest_centroid(emb: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """Index of the nearest centroid (Euclidean) per row."""
    return distance_matrix(emb, centroids).argmin(1)
