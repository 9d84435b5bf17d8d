"""Curricula moved once per training iteration by the failure rate: the termination threshold
(the deviation that ends an episode starts loose, 1.5 m, so an untrained policy sees whole
motions, and tightens as the policy gets better) and the guide's strength (from 1 to 0)."""

from __future__ import annotations

from train.envs.config import AssistConfig, TerminationConfig


class TerminationCurriculum:
    """Holds the current threshold and moves it once per training iteration."""

    def __init__(self, cfg: TerminationConfig):
        self.cfg = cfg
        self.threshold = cfg.start_m
        self.iteration = 0

    def update(self, fail_rate: float | None) -> float:
        """After an iteration whose episodes failed (terminated early) at ``fail_rate``
        (failures per finished episode; None: no episode finished, adaptive holds);
        returns the new threshold."""
        c = self.cfg
        self.iteration += 1
        if c.schedule == "linear":
            frac = min(1.0, self.iteration / c.anneal_iters)
            self.threshold = c.start_m + frac * (c.end_m - c.start_m)
        elif c.schedule == "adaptive" and fail_rate is not None:
            if fail_rate < c.target_fail:
                self.threshold = max(c.end_m, self.threshold * c.decay)
            elif fail_rate > 2.0 * c.target_fail:
                self.threshold = min(c.start_m, self.threshold / c.decay)
        return self.threshold

    def state_dict(self) -> dict:
        return {"threshold": self.threshold, "iteration": self.iteration}

    def load_state_dict(self, s: dict) -> None:
        self.threshold = float(s["threshold"])
        self.iteration = int(s["iteration"])


class AssistCurriculum:
    """The guide's strength in [0, start], moved once per training iteration."""

    def __init__(self, cfg: AssistConfig):
        self.cfg = cfg
        self.scale = cfg.start if cfg.enabled else 0.0
        self.iteration = 0

    def update(self, fail_rate: float | None) -> float:
        """As ``TerminationCurriculum.update``, for the strength; returns the new one."""
        c = self.cfg
        self.iteration += 1
        if not c.enabled:
            return self.scale
        if c.schedule == "linear":
            self.scale = c.start * max(0.0, 1.0 - self.iteration / c.anneal_iters)
        elif c.schedule == "adaptive" and fail_rate is not None:
            if fail_rate < c.target_fail:
                self.scale = max(0.0, self.scale - c.step)
            elif fail_rate > 2.0 * c.target_fail:
                self.scale = min(c.start, self.scale + c.step)
        return self.scale

    def state_dict(self) -> dict:
        return {"scale": self.scale, "iteration": self.iteration}

    def load_state_dict(self, s: dict) -> None:
        self.scale = float(s["scale"])
        self.iteration = int(s["iteration"])
