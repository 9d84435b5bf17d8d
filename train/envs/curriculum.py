"""The termination curriculum: the deviation that ends an episode starts loose (1.5 m, so
an untrained policy sees whole motions) and tightens as the policy gets better."""

from __future__ import annotations

from train.envs.config import TerminationConfig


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
