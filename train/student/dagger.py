"""DAgger on the tracking environment: the mixture rollout, the teacher's labels, the
aggregated buffer and the regression step.

Each control step, for all N envs at once:

1. the student's condition: the 750-value history (``TrackingEnv.student_obs``, built with
   ``policies.observation.proprio`` as the daemon builds it) and the latent token of the
   env's clip at its elapsed time (``ClipLatents``), or the 69 reference targets for the
   explicit-reference student;
2. the teacher's action on its own observation (with ``family_teachers``, the teacher of the
   env's clip: ``train.student.teachers``), turned into absolute joint targets
   (``TrackingEnv.teacher_targets``: around the next reference frame for a residual
   teacher) and re-expressed as the student's home-relative action ``(q - home) / 0.25``,
   the label;
3. the student's action from its run-time form (``policies.student_fast``, what the
   artifact runs: DDIM from zero noise, as ``rgd serve`` runs it by default);
4. each env executes the teacher's targets with probability beta, else the student's.

Every visited state is stored with its label in ``ReplayBuffer`` (a ring: the oldest go
first once it is full); a student with an ``action_horizon`` H > 1 gets the teacher's labels
of that state and the next H - 1 states its env visits (``ChunkLabels``). ``update``
minimizes the student's own loss (x0 regression for the diffusion students, MSE for the MLP)
on uniform mini-batches of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from policies.ensemble import ensembled_act, make_ensemble
from policies.observation import ACTION_DIM, HISTORY_DIM, REFERENCE_DIM, action_to_q, q_to_action
from policies.student_fast import fast_student
from train.envs.tracking_env import NonFiniteError, TrackingEnv, first_bad
from train.student.latents import ClipLatents, IdleLatents
from train.student.teachers import LabelTeachers


class NonFiniteRollout(RuntimeError):
    """NaN or inf during a rollout or an update; ``step`` and ``env`` say where."""

    def __init__(self, what: str, step: int, env: int):
        super().__init__(f"non-finite {what} at rollout step {step}, environment {env}")
        self.what, self.step, self.env = what, step, env


class ReplayBuffer:
    """Aggregated (history, condition, label) samples, at most ``capacity``, FIFO; a label is
    ``horizon`` actions, the one of the sample's own state first."""

    def __init__(self, capacity: int, cond_dim: int, horizon: int = 1):
        self.capacity, self.cond_dim = capacity, cond_dim
        self.history = np.zeros((capacity, HISTORY_DIM), np.float32)
        self.cond = np.zeros((capacity, cond_dim), np.float32)
        self.label = np.zeros((capacity, ACTION_DIM * horizon), np.float32)
        self.size = 0
        self.head = 0
        self.added = 0

    def add(self, history: np.ndarray, cond: np.ndarray, label: np.ndarray) -> None:
        n = len(history)
        idx = (self.head + np.arange(n)) % self.capacity
        self.history[idx], self.cond[idx], self.label[idx] = history, cond, label
        self.head = int((self.head + n) % self.capacity)
        self.size = int(min(self.capacity, self.size + n))
        self.added += n

    def sample(self, batch: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        i = rng.integers(0, self.size, size=min(batch, self.size))
        return tuple(torch.from_numpy(a[i]) for a in (self.history, self.cond, self.label))

    def stats(self, std_floor: float = 0.0) -> dict[str, np.ndarray]:
        """Mean and std (at least ``std_floor``) of the stored inputs, for the normalizers:
        the first rollout is the teacher's, where some inputs barely move, and dividing by
        their tiny spread would blow up every state the student later strays into."""
        s = slice(0, self.size)
        h, c = self.history[s], self.cond[s]
        return {
            "history_mean": h.mean(0), "history_std": np.maximum(h.std(0), std_floor),
            "cond_mean": c.mean(0), "cond_std": np.maximum(c.std(0), std_floor),
        }  # fmt: skip

    def state_dict(self) -> dict:
        s = slice(0, self.size)
        return {"history": self.history[s].copy(), "cond": self.cond[s].copy(),
                "label": self.label[s].copy(), "head": self.head, "added": self.added}  # fmt: skip

    def load_state_dict(self, st: dict) -> None:
        n = len(st["label"])
        self.history[:n], self.cond[:n], self.label[:n] = st["history"], st["cond"], st["label"]
        self.size, self.head, self.added = n, int(st["head"]), int(st["added"])


class ChunkLabels:
    """Holds each step's samples until the teacher has labelled the next ``horizon - 1``
    states of the same envs; an env whose episode ends first repeats its episode's last label
    (the robot is reset, and the next labels belong to another motion). Samples still waiting
    at the end of a rollout wait on into the next one, as the envs do."""

    def __init__(self, horizon: int):
        self.horizon = horizon
        self.pending: list[list] = []  # [history, cond, [labels...], open (N,) bool]

    def step(
        self, history: np.ndarray, cond: np.ndarray, label: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """This step's samples in; the samples whose chunk this label completes out."""
        self.pending.append([history, cond, [], np.ones(len(label), bool)])
        for p in self.pending:
            p[2].append(np.where(p[3][:, None], label, p[2][-1]) if p[2] else label)
        if len(self.pending[0][2]) < self.horizon:
            return None
        h, c, labels, _ = self.pending.pop(0)
        return h, c, np.concatenate(labels, 1)

    def episodes_ended(self, envs: np.ndarray) -> None:
        for p in self.pending:
            p[3][envs] = False


def beta_at(it: int, start: float, end: float, anneal_iters: int) -> float:
    """Teacher share of the mixture at iteration ``it`` (linear from start to end)."""
    f = min(1.0, it / anneal_iters)
    return float(start + (end - start) * f)


@dataclass
class RolloutStats:
    steps: int
    teacher_share: float
    label_mse: float  # the student's rollout actions vs the teacher's labels
    episodes: int
    failures: int
    seconds: float


class DaggerCollector:
    """Runs the mixture in ``env`` and fills ``buffer``; keeps each env's latent variant."""

    def __init__(
        self,
        env: TrackingEnv,
        teachers: LabelTeachers,
        student: nn.Module,
        latents: ClipLatents | None,
        buffer: ReplayBuffer,
        explicit: bool,
        ddim_steps: int,
        noise: str = "zero",
        seed: int = 0,
        idle: IdleLatents | None = None,
    ):
        if not explicit and latents is None:
            raise ValueError("a latent-conditioned student needs latents")
        if latents is not None and latents.num_clips != env.lib.num_clips:
            raise ValueError(f"latents for {latents.num_clips} clips, env has {env.lib.num_clips}")
        self.env, self.teachers, self.student = env, teachers, student
        self.latents, self.buffer, self.explicit = latents, buffer, explicit
        self.ddim_steps, self.noise = ddim_steps, noise
        self.chunks = ChunkLabels(student.cfg.action_horizon)
        decay = student.cfg.ensemble_decay  # the rollouts act as the artifact will
        self.ensemble = make_ensemble(env.n, student.cfg.action_horizon, ACTION_DIM, decay)
        self.rng = np.random.default_rng(seed + 17)
        self.variant = (
            latents.draw(env.clip, self.rng) if latents is not None else np.zeros(env.n, np.int64)
        )
        if env.hold_frames and not explicit and idle is None:
            raise ValueError("episodes with a settle phase need the idle latent")
        self.idle = idle
        self.idle_variant = np.zeros(env.n, np.int64)
        self.idle_offset_s = np.zeros(env.n)
        if idle is not None:
            self._draw_idle(np.arange(env.n))

    def _draw_idle(self, ids: np.ndarray) -> None:
        """A fresh idle sequence and loop phase per env: the daemon's idle latent loops from
        its own start, so the settle phase begins at any of its tokens."""
        v = self.rng.integers(len(self.idle.sequences), size=len(ids))
        self.idle_variant[ids] = v
        self.idle_offset_s[ids] = self.rng.uniform(0.0, self.idle.length_s[v])

    def condition(self) -> np.ndarray:
        """(N, C): latent token at each env's time, or its reference targets (explicit)."""
        e = self.env
        if self.explicit:
            return e.obs[:, -REFERENCE_DIM:].copy()
        z = self.latents.tokens(e.clip, self.variant, e.frame)
        past = np.flatnonzero(e.past_end()) if self.idle is not None else ()
        if len(past):  # the settle phase: the idle latent, timed from the clip's end
            t = (e.frame[past] - e.lib.length[e.clip[past]]) / e.lib.fps
            z[past] = self.idle.tokens(self.idle_variant[past], self.idle_offset_s[past] + t)
        return z

    def labels(self) -> tuple[np.ndarray, np.ndarray]:
        """The teachers' absolute targets (N, 23), each env by its clip's teacher, and their
        home-relative form (the labels)."""
        a = self.teachers.action_mean(self.env.obs, self.env.clip)
        q = self.env.teacher_targets(a)
        return q, q_to_action(q).astype(np.float32)

    @torch.no_grad()
    def student_actions(self, history: np.ndarray, cond: np.ndarray) -> np.ndarray:
        n = len(history)
        noise = (
            torch.from_numpy(self.rng.standard_normal((n, ACTION_DIM)).astype(np.float32))
            if self.noise == "gaussian"
            else torch.zeros(n, ACTION_DIM)
        )
        h, c = torch.from_numpy(history), torch.from_numpy(cond)
        if self.ensemble is not None:
            return ensembled_act(self._runtime, self.ensemble, h, c, noise, self.ddim_steps)
        return self._runtime(h, c, noise).double().numpy()

    def collect(self, steps: int, beta: float) -> RolloutStats:
        import time

        env, t0 = self.env, time.perf_counter()
        # the run-time form of the current weights (what the artifact will run; ~3x faster
        # than the training module's DDIM loop, equal to it within 1e-5)
        self._runtime = fast_student(self.student.eval(), self.ddim_steps)
        se, teacher_steps, episodes, failures = 0.0, 0, 0, 0
        for t in range(steps):
            hist, cond = env.student_obs(), self.condition()
            for what, x in (("student history", hist), ("condition", cond)):
                bad = first_bad(x)
                if bad is not None:
                    raise NonFiniteRollout(what, t, bad)
            q_teacher, label = self.labels()
            bad = first_bad(label)
            if bad is not None:
                raise NonFiniteRollout("teacher action", t, bad)
            a_student = self.student_actions(hist, cond)
            bad = first_bad(a_student)
            if bad is not None:
                raise NonFiniteRollout("student action", t, bad)
            use_teacher = self.rng.random(env.n) < beta
            q = np.where(use_teacher[:, None], q_teacher, action_to_q(a_student))
            done_chunks = self.chunks.step(hist, cond, label)
            if done_chunks is not None:
                self.buffer.add(*done_chunks)
            se += float(((a_student - label) ** 2).mean(1).sum())
            teacher_steps += int(use_teacher.sum())
            try:
                res = env.step_targets(q)
            except NonFiniteError as e:
                raise NonFiniteRollout(e.what, t, e.env) from None
            done = np.flatnonzero(res.terminated | res.truncated)
            self.chunks.episodes_ended(done)
            if self.ensemble is not None:
                self.ensemble.reset(done)
            if len(done) and self.latents is not None:
                self.variant[done] = self.latents.draw(env.clip[done], self.rng)
            if len(done) and self.idle is not None:
                self._draw_idle(done)
            episodes += len(res.episodes)
            failures += sum(ep["failed"] for ep in res.episodes)
        n = steps * env.n
        return RolloutStats(n, teacher_steps / n, se / n, episodes, failures,
                            time.perf_counter() - t0)  # fmt: skip


def update(
    student: nn.Module,
    opt: torch.optim.Optimizer,
    buffer: ReplayBuffer,
    updates: int,
    batch: int,
    max_grad_norm: float,
    rng: np.random.Generator,
    gen: torch.Generator,
) -> float:
    """``updates`` gradient steps of the student's loss; the mean loss."""
    student.train()
    total = 0.0
    for k in range(updates):
        h, c, y = buffer.sample(batch, rng)
        loss = student.loss(y, h, c, generator=gen)
        if not torch.isfinite(loss):
            raise NonFiniteRollout("student loss", k, -1)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(student.parameters(), max_grad_norm)
        opt.step()
        total += float(loss.detach())
    student.eval()
    return total / updates


@torch.no_grad()
def imitation_loss(
    student: nn.Module,
    history: torch.Tensor,
    cond: torch.Tensor,
    label: torch.Tensor,
    ddim_steps: int,
    seed: int = 0,
) -> dict[str, float]:
    """On a fixed set: the training loss (fixed noise draws) and the MSE of the student's
    run-time action (DDIM from zero noise) against the teacher's labels (of the executed
    action, the first of a chunk)."""
    student.eval()
    g = torch.Generator().manual_seed(seed)
    loss = float(student.loss(label, history, cond, generator=g))
    first = label[:, :ACTION_DIM]
    act = student.sample(history, cond, torch.zeros_like(first), ddim_steps)
    return {"loss": loss, "action_mse": float((act - first).pow(2).mean())}
