"""Causal adaptive sampling (DESIGN.md): start where the policy fails, and a little before.

Each clip is split into K equal intervals with weights (initially uniform). A rollout that
fails in interval t adds ``gamma^(t-i) * p`` to every interval ``i in [t-s, t]`` (the cause of
a failure usually precedes it, and decays with distance), then the clip's weights are
renormalized. A start frame is drawn by choosing an interval from the multinomial and a frame
uniformly inside it. Disabled, start frames are uniform over the clip (the ablation).
"""

from __future__ import annotations

import numpy as np

from train.envs.config import CASConfig


class CausalAdaptiveSampler:
    """Per-clip interval weights and the draws they imply."""

    def __init__(self, lengths: np.ndarray, cfg: CASConfig, frames_left: int = 1):
        self.cfg = cfg
        self.lengths = np.asarray(lengths, dtype=np.int64)
        self.frames_left = frames_left
        k = cfg.intervals
        self.weights = np.full((len(self.lengths), k), 1.0 / k)
        self.failures = np.zeros((len(self.lengths), k), dtype=np.int64)

    def usable(self, clip: int) -> int:
        """Frames a start may be drawn from: all but the last ``frames_left`` (>= 1)."""
        return max(1, int(self.lengths[clip]) - self.frames_left)

    def interval_of(self, clip: int, frame: int) -> int:
        k = self.cfg.intervals
        return int(min(k - 1, max(0, frame * k // self.usable(clip))))

    def bounds(self, clip: int, interval: int) -> tuple[int, int]:
        """Frames [lo, hi) of ``interval`` in ``clip`` (never empty)."""
        n, k = self.usable(clip), self.cfg.intervals
        lo = interval * n // k
        return lo, max(lo + 1, (interval + 1) * n // k)

    def update(self, clip: int, frame: int) -> None:
        """A rollout of ``clip`` failed at ``frame``."""
        c = self.cfg
        t = self.interval_of(clip, frame)
        self.failures[clip, t] += 1
        i = np.arange(max(0, t - c.span), t + 1)
        self.weights[clip, i] += c.gamma ** (t - i) * c.p
        self.weights[clip] /= self.weights[clip].sum()

    def sample(self, clip: int, rng: np.random.Generator) -> int:
        if not self.cfg.enabled:
            return int(rng.integers(0, self.usable(clip)))
        k = int(rng.choice(self.cfg.intervals, p=self.weights[clip]))
        lo, hi = self.bounds(clip, k)
        return int(rng.integers(lo, hi))

    def stats(self) -> dict[str, float]:
        """Logged: how far the weights moved from uniform and where failures sit. Disabled,
        the weights are still updated (what CAS would have drawn from, for the ablation's
        comparison) and ``sampling`` is 0: they did not pick the start frames."""
        k = self.cfg.intervals
        ent = -(self.weights * np.log(self.weights + 1e-12)).sum(1).mean()
        tot = self.failures.sum(0)
        where = float((tot * np.arange(k)).sum() / max(1, tot.sum()) / max(1, k - 1))
        return {
            "max_weight": float(self.weights.max()),
            "entropy_ratio": float(ent / np.log(k)) if k > 1 else 1.0,
            "failures": float(self.failures.sum()),
            "failure_position": where,
            "sampling": float(self.cfg.enabled),
        }

    def state_dict(self) -> dict:
        return {"weights": self.weights.copy(), "failures": self.failures.copy()}

    def load_state_dict(self, s: dict) -> None:
        if s["weights"].shape != self.weights.shape:
            raise ValueError("CAS state does not match this motion library")
        self.weights[:] = s["weights"]
        self.failures[:] = s["failures"]
