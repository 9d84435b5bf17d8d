"""Which clip an episode starts in. ``duration`` and ``uniform`` are fixed; ``failure`` draws
clips in proportion to ``duration x (floor + failure rate)``, the rate an exponential moving
average over the clip's finished episodes, so the clips the policy still fails get more of the
samples. CAS then picks the start inside the clip: it moves samples within a clip, this
between clips (the locomotion clips the policy keeps failing are ~a quarter of the data).
``clip_family_weights`` multiply any of the three by a fixed weight per motion family: a
fine-tune that keeps every family in the mix while the gait clips get four times their share."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from sim.g1_motion import MotionFileError
from train.data.heldout import FamilyError, require_present
from train.envs.config import ClipFailureConfig


def require_clips_of(
    wanted: Iterable[str], families: list[str], where: str, purpose: str, hint: str = ""
) -> None:
    """``MotionFileError`` naming the data's families unless each of ``wanted`` has clips
    (``purpose``: what they are wanted for; ``hint``: appended, e.g. where they came from)."""
    try:
        require_present(set(wanted), set(families), where, purpose)
    except FamilyError as e:
        raise MotionFileError(f"{e}{hint}") from None


def check_family_weights(
    weights: dict[str, float], families: list[str], where: str, hint: str = ""
) -> None:
    """Each weighted family has clips (else ``MotionFileError``, see ``require_clips_of``)."""
    require_clips_of(weights, families, where, " to weight (clip_family_weights)", hint)


def family_multipliers(families: list[str], weights: dict[str, float]) -> np.ndarray:
    """(C,) each clip's family weight; 1 for a family not named."""
    return np.array([weights.get(f, 1.0) for f in families], dtype=np.float64)


class ClipSampler:
    """Per-clip failure rates (EMA over finished episodes) and the clip draws they imply."""

    def __init__(
        self,
        lengths: np.ndarray,
        weighting: str,
        cfg: ClipFailureConfig,
        multipliers: np.ndarray | None = None,
    ):
        self.weighting, self.cfg = weighting, cfg
        self.lengths = np.asarray(lengths, dtype=np.float64)
        self.fail_rate = np.full(len(self.lengths), cfg.initial_rate)
        self.mult = np.ones(len(self.lengths)) if multipliers is None else multipliers

    def probs(self) -> np.ndarray:
        if self.weighting == "uniform":
            w = np.ones_like(self.lengths)
        elif self.weighting == "duration":
            w = self.lengths.copy()
        else:
            w = self.lengths * (self.cfg.floor + self.fail_rate)
        w = w * self.mult
        return w / w.sum()

    def update(self, clip: int, failed: bool) -> None:
        """An episode of ``clip`` finished (``failed``: terminated early)."""
        a = self.cfg.ema
        self.fail_rate[clip] += a * (float(failed) - self.fail_rate[clip])

    def sample(self, rng: np.random.Generator) -> int:
        return int(rng.choice(len(self.lengths), p=self.probs()))

    def stats(self) -> dict[str, float]:
        """Logged: the most-drawn clip's share against its duration share, and the mean rate."""
        p, d = self.probs(), self.lengths / self.lengths.sum()
        return {"max_boost": float(np.max(p / d)), "mean_fail_rate": float(self.fail_rate.mean())}

    def state_dict(self) -> dict:
        return {"fail_rate": self.fail_rate.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.fail_rate[:] = s["fail_rate"]
