"""``run_train_teacher``: the whole teacher recipe, resumable.

Stage ``all``: PPO on every training clip for ``stage1_iters``. Then the error-based filter
(rank 0 tracks every clip with the first policy; ``filter.json`` says what it dropped and why)
and stage ``general``: PPO on the kept clips, warm-started from the first policy, for
``stage2_iters``. The run folder holds ``config.json`` (the resolved config), ``metrics.jsonl``
(one line per iteration: return, every reward term, CAS, curriculum, env steps/s, losses,
evaluations), ``tb/`` (the same as TensorBoard scalars), ``checkpoints/`` and
``teacher.pt`` (the final networks), and ``best_teacher.pt`` with ``best.json`` (the networks
of the evaluation with the highest held-out success so far); with ``keep_evaluated``,
``evaluated/teacher_<it>.pt`` (the networks of every evaluation).

``batch_schedule`` grows the samples per update during the run: at each of its iterations the
run continues from its best networks with more environments, a fresh optimizer, CAS and
curricula, as a new ``--init-from`` run would (small updates first, then larger ones: the
order that trained the best teachers here, in one command).
"""

from __future__ import annotations

import contextlib
import json
import signal
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch.distributions import Normal

from policies.teacher import TeacherActorCritic
from train.envs.clip_sampling import check_family_weights
from train.envs.config import REWARD_TERMS, on_physics
from train.envs.motion_lib import MotionLibrary, select_motions, with_slowed_copies
from train.envs.tracking_env import NonFiniteError, TrackingEnv, first_bad
from train.metrics.tracking import summarize
from train.teacher import checkpoint as ck
from train.teacher.config import TeacherTrainConfig
from train.teacher.dist import Dist, close_dist, init_dist
from train.teacher.evaluate import eval_latency, evaluate, filter_errors, teacher_act
from train.teacher.ppo import PPO, RolloutBuffer, gae

Progress = Callable[[int, int, dict], None]
BEST, BEST_TEACHER, EVALUATED = "best.json", "best_teacher.pt", "evaluated"


class TrainingStopped(RuntimeError):
    """Training cannot go on (NaN in a rollout or an update); the message says where."""


class _Stop:
    """SIGTERM/SIGINT: finish the iteration, checkpoint, return."""

    def __init__(self) -> None:
        self.flag = False
        self._old: dict = {}

    def __enter__(self) -> _Stop:
        for s in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(ValueError):  # not the main thread
                self._old[s] = signal.signal(s, self._set)
        return self

    def _set(self, *_a) -> None:
        self.flag = True

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


class InitMismatch(ValueError):
    """``init_from`` names a policy of another network shape."""


class TeacherTrainer:
    """Holds the run's state; ``iterate`` does one PPO iteration."""

    def __init__(self, cfg: TeacherTrainConfig, dist: Dist, resume: bool = False):
        self.cfg, self.dist = cfg, dist
        # the physics threads are shared out among the ranks (2 ranks x 1 thread on 2 cores)
        threads = max(1, cfg.env.nthread // dist.world)
        self.env_cfg = cfg.env.model_copy(update={"nthread": threads})
        self.run_dir = Path(cfg.out)
        self.ckpt_dir = self.run_dir / "checkpoints"
        torch.set_num_threads(cfg.torch_threads)
        motions = select_motions(cfg.data, cfg.train_split, cfg.max_clips, cfg.exclude_families)
        sc = cfg.slow_copies
        self.lib_all = MotionLibrary.from_motions(
            with_slowed_copies([m for _, m in motions], sc.speeds, sc.families)
        )
        check_family_weights(cfg.env.clip_family_weights, self.lib_all.families, str(cfg.data))
        self.lib_eval = self._eval_library()
        torch.manual_seed(cfg.seed)
        self.policy = TeacherActorCritic(cfg.net)
        dist.broadcast_module(self.policy)
        self.ppo = PPO(self.policy, cfg.ppo, dist, cfg.seed)
        torch.manual_seed(cfg.seed + 1 + dist.rank)  # action noise differs per rank
        self.iteration, self.stage, self.kept = 0, "all", list(self.lib_all.names)
        self.env_steps = 0  # summed over the ranks; per iteration it grows with batch_schedule
        self.last_ckpt: Path | None = None
        if resume and ck.latest(self.ckpt_dir) is not None:
            self._load()
        else:
            if resume:
                raise FileNotFoundError(f"{self.ckpt_dir}: no checkpoint to resume from")
            self.env = TrackingEnv(self.env_cfg, self.lib_all, dist.rank)
            if cfg.init_from:
                self._init_from(cfg.init_from)
            else:
                self._warm_normalizer()
        self.ppo.bound_std()  # a warm start's learnt std may be above ppo.max_std
        self._new_buffer()
        self.writer = None
        if dist.main:
            from torch.utils.tensorboard import SummaryWriter

            cfg.save(self.run_dir / "config.json")
            self.writer = SummaryWriter(str(self.run_dir / "tb"))
            if not resume:  # a new run in an old folder does not compete with its best
                for name in (BEST, BEST_TEACHER):
                    (self.run_dir / name).unlink(missing_ok=True)

    def _new_buffer(self) -> None:
        e = self.env
        self.buf = RolloutBuffer(self.cfg.ppo.steps_per_env, e.n, e.obs_dim, e.critic_dim, 23)

    def maybe_grow_batch(self) -> bool:
        """At a ``batch_schedule`` step: the new env count, started as ``--init-from`` starts a
        run (the best networks so far, a fresh optimizer, CAS and curricula), in place."""
        n = self.cfg.num_envs_at(self.iteration)
        if n == self.env.n:
            return False
        self.dist.barrier()  # rank 0 may have just written best_teacher.pt
        best = self.run_dir / BEST_TEACHER
        if self.cfg.batch_from_best and best.is_file():
            self._init_from(str(best))
        self.env_cfg = self.env_cfg.model_copy(update={"num_envs": n})
        self._rebuild_env()
        self.ppo = PPO(self.policy, self.cfg.ppo, self.dist, self.cfg.seed + self.iteration)
        self.ppo.bound_std()
        self._new_buffer()
        return True

    def _eval_library(self) -> MotionLibrary | None:
        if self.cfg.eval_every <= 0:
            return None
        try:
            lib = MotionLibrary.from_dir(self.cfg.data, self.cfg.eval_split, self.cfg.eval_clips)
        except FileNotFoundError:
            return None
        return lib

    def _init_from(self, path: str) -> None:
        """The policy of another run (its normalizers included); refused, naming the field,
        when its network config differs from this run's."""
        policy, _ = ck.load_teacher(path)
        theirs, ours = policy.cfg.model_dump(), self.cfg.net.model_dump()
        diff = sorted(k for k in ours if theirs.get(k) != ours[k])
        if diff:
            raise InitMismatch(
                f"--init-from {path}: its network differs in {diff} "
                f"({', '.join(f'{k}={theirs.get(k)!r} vs {ours[k]!r}' for k in diff)})"
            )
        self.policy.load_state_dict(policy.state_dict())

    def _warm_normalizer(self) -> None:
        """Observation statistics from ``warmup_steps`` steps of the initial policy, so the
        first update does not see features whose spread at the reset states is ~0."""
        obs, cobs = [self.env.obs.copy()], [self.env.critic_obs.copy()]
        for _ in range(self.cfg.warmup_steps):
            with torch.no_grad():
                a = self.policy.distribution(torch.as_tensor(self.env.obs)).sample()
            res = self.env.step(a.double().numpy())
            obs.append(res.obs)
            cobs.append(res.critic_obs)
        o = self.dist.gather_cat(torch.as_tensor(np.concatenate(obs)))
        c = self.dist.gather_cat(torch.as_tensor(np.concatenate(cobs)))
        self.policy.update_normalization(o, c)

    # ------------------------------------------------------------------ rollout
    def _collect(self) -> dict:
        env, buf, pol, gamma = self.env, self.buf, self.policy, self.cfg.ppo.gamma
        buf.clear()
        terms = {k: 0.0 for k in REWARD_TERMS}
        episodes: list[dict] = []
        for t in range(self.cfg.ppo.steps_per_env):
            obs, cobs = torch.tensor(env.obs), torch.tensor(env.critic_obs)  # copies: step() reuses
            with torch.no_grad():
                mean = pol.action_mean(obs)
                bad = first_bad(mean.numpy())
                if bad is not None:
                    what = "observation" if first_bad(env.obs) == bad else "policy output"
                    self._stop(what, bad, t)
                d = Normal(mean, pol.log_std.exp().expand_as(mean))
                a = d.sample()
                value = pol.value(cobs)
            try:
                res = env.step(a.double().numpy())
            except NonFiniteError as e:
                self._stop(e.what, e.env, t)
            reward = torch.as_tensor(res.reward, dtype=torch.float32)
            if res.truncated.any():
                ids = np.flatnonzero(res.truncated)
                with torch.no_grad():
                    v_final = pol.value(torch.as_tensor(res.final_critic_obs[ids]))
                reward[ids] += gamma * v_final
            done = torch.as_tensor(res.terminated | res.truncated, dtype=torch.float32)
            buf.add(
                obs=obs, critic_obs=cobs, actions=a, log_prob=d.log_prob(a).sum(-1),
                mean=d.mean, std=d.stddev, values=value, rewards=reward, dones=done,
            )  # fmt: skip
            for k, v in res.terms.items():
                terms[k] += float(v.mean()) / self.cfg.ppo.steps_per_env
            episodes += res.episodes
        with torch.no_grad():
            last = pol.value(torch.as_tensor(env.critic_obs))
        r = buf.r
        r.advantages, r.returns = gae(r.rewards, r.values, r.dones, last, gamma, self.cfg.ppo.lam)
        return {"terms": terms, "episodes": episodes}

    def _stop(self, what: str, env: int, step: int) -> None:
        where = f"iteration {self.iteration}, step {step}, environment {env}"
        if self.dist.active:
            where += f" (rank {self.dist.rank})"
        last = str(self.last_ckpt) if self.last_ckpt else "none yet"
        raise TrainingStopped(
            f"non-finite {what} at {where}: training stopped; last good checkpoint: {last}"
        )

    # ------------------------------------------------------------------ one iteration
    def iterate(self) -> dict:
        t0 = time.perf_counter()
        roll = self._collect()
        t1 = time.perf_counter()
        stats = self.ppo.update(self.buf.r)
        if not all(bool(torch.isfinite(p).all()) for p in self.policy.parameters()):
            self._stop("parameters after the PPO update", -1, -1)
        flat = lambda x: x.reshape(-1, x.shape[-1])  # noqa: E731
        o = self.dist.gather_cat(flat(self.buf.r.obs))
        c = self.dist.gather_cat(flat(self.buf.r.critic_obs))
        self.policy.update_normalization(o, c)
        t2 = time.perf_counter()
        self.iteration += 1
        return self._log_stats(roll, stats, t1 - t0, t2 - t0)

    def _log_stats(self, roll: dict, stats: dict, t_roll: float, t_iter: float) -> dict:
        env, eps, w = self.env, roll["episodes"], self.cfg.env.rewards.weights()
        n_steps = env.n * self.cfg.ppo.steps_per_env
        fails, n_eps, ret_sum, len_sum, steps_sum = self.dist.sums(
            sum(e["failed"] for e in eps), len(eps), sum(e["return"] for e in eps),
            sum(e["steps"] for e in eps), n_steps / t_roll,
        )  # fmt: skip
        fail_rate = fails / n_eps if n_eps else None
        thr = env.curriculum.update(fail_rate)
        assist = env.assist.update(fail_rate)
        out = {"iteration": self.iteration, "stage": self.stage, **stats}
        for k, v in roll["terms"].items():
            out[f"reward/{k}"] = v
            out[f"reward_weighted/{k}"] = v * w[k] * env.dt
        out["reward/total_per_step"] = float(self.buf.r.rewards.mean())
        if n_eps:
            out["episode/return"] = ret_sum / n_eps
            out["episode/length_s"] = len_sum / n_eps * env.dt
            out["episode/fail_rate"] = fail_rate
        out["curriculum/threshold_m"] = thr
        out["curriculum/assist"] = assist
        out.update({f"cas/{k}": v for k, v in env.cas.stats().items()})
        out.update({f"clips/{k}": v for k, v in env.clips.stats().items()})
        out["perf/env_steps_per_s"] = steps_sum  # rollout: physics, PD, rewards, obs, policy
        out["perf/iter_steps_per_s"] = n_steps * self.dist.world / t_iter  # with the update
        self.env_steps += n_steps * self.dist.world
        out["perf/env_steps"] = self.env_steps
        out["batch/num_envs"] = env.n
        return out

    # ------------------------------------------------------------------ stages
    def maybe_filter(self) -> None:
        """At the end of stage 1: filter the clips, move to the general teacher."""
        cfg = self.cfg
        if self.stage != "all" or self.iteration != cfg.stage1_iters or cfg.stage2_iters == 0:
            return
        path = self.run_dir / "filter.json"
        if cfg.filter.enabled:
            if self.dist.main:
                rows = filter_errors(teacher_act(self.policy), self.lib_all, cfg.env, cfg.filter)
                kept = [r["clip"] for r in rows if r["kept"]] or [r["clip"] for r in rows]
                report = {"threshold": cfg.filter.threshold, "alpha": cfg.filter.alpha,
                          "beta": cfg.filter.beta, "kept": len(kept), "clips": len(rows),
                          "dropped": [r for r in rows if not r["kept"]], "all": rows}  # fmt: skip
                self.run_dir.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(report, indent=1) + "\n")
            self.dist.barrier()
            self.kept = [r["clip"] for r in json.loads(path.read_text())["all"] if r["kept"]]
            self.kept = self.kept or list(self.lib_all.names)
        self.stage = "general"
        self._rebuild_env(
            curriculum=self.env.curriculum.state_dict(), assist=self.env.assist.state_dict()
        )

    def _rebuild_env(self, curriculum: dict | None = None, assist: dict | None = None) -> None:
        lib = self.lib_all
        if self.stage == "general":
            names = {n: i for i, n in enumerate(self.lib_all.names)}
            lib = self.lib_all.subset([names[n] for n in self.kept])
        if getattr(self, "env", None) is not None:
            self.env.close()
        self.env = TrackingEnv(self.env_cfg, lib, self.dist.rank)
        if curriculum is not None:
            self.env.curriculum.load_state_dict(curriculum)
        if assist is not None:
            self.env.assist.load_state_dict(assist)

    def evaluate(self) -> dict | None:
        if self.lib_eval is None or not self.dist.main:
            return None
        lat = self.cfg.eval_latency_ms
        env = on_physics(self.cfg.env, self.cfg.eval_physics)
        clips = evaluate(teacher_act(self.policy), self.lib_eval, env, latency_ms=lat)
        out = summarize(clips)
        (self.run_dir / "eval").mkdir(parents=True, exist_ok=True)
        (self.run_dir / "eval" / f"eval_{self.iteration:06d}.json").write_text(
            json.dumps(
                {
                    "summary": out,
                    "latency_ms": list(eval_latency(lat)),
                    "physics_dt": env.sim.physics_dt,
                    "lowlevel_hz": env.sim.lowlevel_hz,
                    "clips": [c.to_dict() for c in clips],
                },
                indent=1,
            )  # fmt: skip
        )
        return out

    # ------------------------------------------------------------------ checkpoints
    def save(self) -> None:
        it = self.iteration
        mine = {"env": self.env.state_dict(), "torch_rng": torch.get_rng_state()}
        ck.save_rank(self.ckpt_dir, it, self.dist.rank, mine)
        self.dist.barrier()
        if self.dist.main:
            shared = {"iteration": it, "stage": self.stage, "kept": self.kept,
                      "policy": self.policy.state_dict(), "ppo": self.ppo.state_dict(),
                      "env_steps": self.env_steps,
                      "config": self.cfg.model_dump(mode="json")}  # fmt: skip
            self.last_ckpt = ck.save_shared(
                self.ckpt_dir, it, shared, self.dist.world, self.cfg.keep_checkpoints
            )
        self.dist.barrier()

    def _load(self) -> None:
        shared, mine = ck.load(self.ckpt_dir, self.dist.rank)
        self.iteration, self.stage, self.kept = shared["iteration"], shared["stage"], shared["kept"]
        self.policy.load_state_dict(shared["policy"])
        self.ppo.load_state_dict(shared["ppo"])
        self.env_cfg = self.env_cfg.model_copy(
            update={"num_envs": self.cfg.num_envs_at(self.iteration)}
        )
        self.env = None  # type: ignore[assignment]
        self._rebuild_env()
        n_steps = self.env.n * self.cfg.ppo.steps_per_env * self.dist.world
        self.env_steps = shared.get("env_steps", self.iteration * n_steps)  # older checkpoints
        self.env.load_state_dict(mine["env"])
        torch.set_rng_state(mine["torch_rng"])
        self.last_ckpt = ck.shared_path(self.ckpt_dir, self.iteration)

    def log(self, row: dict) -> None:
        if not self.dist.main:
            return
        with (self.run_dir / "metrics.jsonl").open("a") as f:
            f.write(json.dumps(row) + "\n")
        for k, v in row.items():
            if isinstance(v, (int, float)) and k != "iteration" and v is not None:
                self.writer.add_scalar(k, v, self.iteration)
        self.writer.flush()

    def _save_teacher(self, name: str) -> Path:
        """The networks as ``load_teacher`` reads them (``teacher.pt``'s format)."""
        p = self.run_dir / name
        ck.atomic_save({"net": self.cfg.net.model_dump(mode="json"),
                         "state_dict": self.policy.state_dict(), "iteration": self.iteration,
                         "env": self.cfg.env.model_dump(mode="json"), "kept": self.kept,
                         "exclude_families": list(self.cfg.exclude_families)}, p)  # fmt: skip
        return p

    def keep_best(self, summary: dict) -> bool:
        """``best_teacher.pt`` and ``best.json`` follow the evaluation with the highest
        held-out success (ties: the larger tracked share, then the earlier iteration): PPO's
        later checkpoints are often worse than an earlier one, and pruning would lose it."""
        if not self.dist.main or not summary.get("clips"):
            return False
        key = [summary["success"], summary["tracked"]]
        path = self.run_dir / BEST
        if path.is_file() and json.loads(path.read_text())["key"] >= key:
            return False
        self._save_teacher(BEST_TEACHER)
        ck.atomic_json({"iteration": self.iteration, "key": key, "summary": summary}, path)
        return True

    def keep_evaluated(self) -> Path | None:
        """The evaluated networks under ``evaluated/`` (``keep_evaluated``): the pruned
        checkpoints would lose the curve's points that ``best_teacher.pt`` does not hold."""
        if not (self.cfg.keep_evaluated and self.dist.main):
            return None
        return self._save_teacher(f"{EVALUATED}/teacher_{self.iteration:06d}.pt")

    def finish(self) -> Path | None:
        return self._save_teacher("teacher.pt") if self.dist.main else None

    def close(self) -> None:
        self.env.close()
        if self.writer is not None:
            self.writer.close()


def run_train_teacher(
    cfg: TeacherTrainConfig, resume: bool = False, progress: Progress | None = None
) -> dict:
    """Train (or continue) a teacher; returns a summary (status, iterations, last metrics)."""
    dist = init_dist()
    trainer = TeacherTrainer(cfg, dist, resume)
    row: dict = {}
    status = "finished"
    try:
        with _Stop() as stop:
            while trainer.iteration < cfg.total_iters:
                trainer.maybe_grow_batch()
                trainer.maybe_filter()
                row = trainer.iterate()
                it = trainer.iteration
                if cfg.eval_every and (it % cfg.eval_every == 0 or it == cfg.total_iters):
                    ev = trainer.evaluate()
                    if ev:
                        row.update({f"eval/{k}": v for k, v in ev.items() if v is not None})
                        row["eval/best"] = trainer.keep_best(ev)
                        trainer.keep_evaluated()
                trainer.log(row)
                if progress is not None and dist.main:
                    progress(it, cfg.total_iters, row)
                stopping = dist.any(stop.flag)
                if it % cfg.save_every == 0 or it == cfg.total_iters or stopping:
                    trainer.save()
                if stopping:
                    status = "interrupted"
                    break
        final = trainer.finish() if status == "finished" else None
    finally:
        trainer.close()
        close_dist(dist)
    best_file = trainer.run_dir / BEST
    best = json.loads(best_file.read_text()) if best_file.is_file() else None
    return {"status": status, "iteration": trainer.iteration, "stage": trainer.stage,
            "run_dir": str(trainer.run_dir), "teacher": str(final) if final else None,
            "last": row, "best": best}  # fmt: skip


__all__ = ["TrainingStopped", "run_train_teacher"]
