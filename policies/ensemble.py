"""Temporal ensembling of action chunks (ACT, Zhao et al. 2023), batched over environments.

A student with ``action_horizon`` H predicts, each tick, its action and the next H - 1. The
action executed at tick t is then the weighted mean of every prediction for t still held:
the one made at t and those made at t - 1, ..., t - H + 1, a prediction made ``age`` ticks
ago weighing ``exp(-decay * age)``. ``decay`` > 0 trusts the newest chunk most (it saw the
latest state); 0 is the plain mean; ACT's own weighting (the oldest most) is a negative
decay. After a reset an env has only its own new chunks to average.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class TemporalEnsemble:
    """Per-env ring of the last ``horizon`` chunks; ``__call__`` adds a chunk, returns actions."""

    def __init__(self, num_envs: int, horizon: int, action_dim: int, decay: float):
        if horizon < 1:
            raise ValueError(f"horizon must be at least 1, not {horizon}")
        self.n, self.horizon, self.action_dim = num_envs, horizon, action_dim
        self.weights = np.exp(-decay * np.arange(horizon))  # by age, newest first
        self.chunks = np.zeros((horizon, num_envs, horizon, action_dim))  # [age, env, k, a]
        self.valid = np.zeros((horizon, num_envs), bool)

    def reset(self, envs: np.ndarray | slice = slice(None)) -> None:
        """Forget the chunks of ``envs`` (all by default): a new episode or a stopped policy."""
        self.valid[:, envs] = False

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"chunks": self.chunks.copy(), "valid": self.valid.copy()}

    def load_state_dict(self, st: dict[str, np.ndarray]) -> None:
        self.chunks, self.valid = st["chunks"].copy(), st["valid"].copy()

    def __call__(self, chunk: np.ndarray) -> np.ndarray:
        """``chunk`` (N, H * A), this tick's predictions; the (N, A) actions to execute."""
        self.chunks = np.roll(self.chunks, 1, axis=0)
        self.valid = np.roll(self.valid, 1, axis=0)
        self.chunks[0] = np.reshape(chunk, (self.n, self.horizon, self.action_dim))
        self.valid[0] = True
        ages = np.arange(self.horizon)
        now = self.chunks[ages, :, ages]  # [age, env, a]: what each chunk says for this tick
        w = self.weights[:, None] * self.valid  # [age, env]
        return (w[..., None] * now).sum(0) / w.sum(0)[:, None]


def make_ensemble(
    num_envs: int, horizon: int, action_dim: int, decay: float | None
) -> TemporalEnsemble | None:
    """The ensemble a student with this ``horizon`` and ``decay`` executes through; None for
    a student that executes each tick's own first action."""
    if decay is None or horizon == 1:
        return None
    return TemporalEnsemble(num_envs, horizon, action_dim, decay)


def ensembled_act(
    module: Any, ensemble: TemporalEnsemble, history: Any, cond: Any, noise: Any, steps: int
) -> np.ndarray:
    """One tick of an ensembling student (an exported or fast module with ``act_chunk``):
    its chunk through ``ensemble``, the (N, A) float64 actions to execute."""
    return ensemble(module.act_chunk(history, cond, noise, steps).double().numpy())


def chunk_settings(student_config: dict[str, Any]) -> tuple[int, float | None]:
    """(action_horizon, ensemble_decay) of a manifest's ``student.config``; artifacts from
    before action chunks have neither: one action, no ensembling."""
    return int(student_config.get("action_horizon", 1)), student_config.get("ensemble_decay")
