"""Curricula moved once per training iteration by the failure rate: the termination threshold
(the deviation that ends an episode starts loose, 1.5 m, so an untrained policy sees whole
motions, and tightens as the policy gets better) and the guide's strength (from 1 to 0)."""

from __future__ import annotations

from train.envs.config import AssistConfig, TerminationConfig


class _Curriculum:
    """A value moved once per training iteration: ``linear`` by the iteration count, or
    ``adaptive`` by the failure rate (a step harder below ``target_fail``, a step easier
    above twice that, held in between or when no episode finished); ``fixed`` holds it."""

    key = "value"  # its name in checkpoints

    def __init__(self, cfg, value: float):
        self.cfg, self.value, self.iteration = cfg, value, 0

    def _linear(self, frac: float) -> float:
        raise NotImplementedError

    def _harder(self, v: float) -> float:
        raise NotImplementedError

    def _easier(self, v: float) -> float:
        raise NotImplementedError

    def _active(self) -> bool:
        return True

    def update(self, fail_rate: float | None) -> float:
        """After an iteration whose episodes failed (terminated early) at ``fail_rate``
        (failures per finished episode, or None); returns the new value."""
        c = self.cfg
        self.iteration += 1
        if not self._active():
            return self.value
        if c.schedule == "linear":
            self.value = self._linear(min(1.0, self.iteration / c.anneal_iters))
        elif c.schedule == "adaptive" and fail_rate is not None:
            if fail_rate < c.target_fail:
                self.value = self._harder(self.value)
            elif fail_rate > 2.0 * c.target_fail:
                self.value = self._easier(self.value)
        return self.value

    def state_dict(self) -> dict:
        return {self.key: self.value, "iteration": self.iteration}

    def load_state_dict(self, s: dict) -> None:
        self.value = float(s[self.key])
        self.iteration = int(s["iteration"])


class TerminationCurriculum(_Curriculum):
    """The deviation [m] that ends an episode, from ``start_m`` towards ``end_m``."""

    key = "threshold"

    def __init__(self, cfg: TerminationConfig):
        super().__init__(cfg, cfg.start_m)

    @property
    def threshold(self) -> float:
        return self.value

    def _linear(self, frac: float) -> float:
        return self.cfg.start_m + frac * (self.cfg.end_m - self.cfg.start_m)

    def _harder(self, v: float) -> float:
        return max(self.cfg.end_m, v * self.cfg.decay)

    def _easier(self, v: float) -> float:
        return min(self.cfg.start_m, v / self.cfg.decay)


class AssistCurriculum(_Curriculum):
    """The guide's strength in [0, start] (0 throughout when the guide is off)."""

    key = "scale"

    def __init__(self, cfg: AssistConfig):
        super().__init__(cfg, cfg.start if cfg.enabled else 0.0)

    @property
    def scale(self) -> float:
        return self.value

    @scale.setter
    def scale(self, v: float) -> None:
        self.value = v

    def _active(self) -> bool:
        return self.cfg.enabled

    def _linear(self, frac: float) -> float:
        return self.cfg.start * (1.0 - frac)

    def _harder(self, v: float) -> float:
        return max(0.0, v - self.cfg.step)

    def _easier(self, v: float) -> float:
        return min(self.cfg.start, v + self.cfg.step)
