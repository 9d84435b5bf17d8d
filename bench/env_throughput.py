"""Throughput of teacher training against the physics-only bound, on this machine, now.

    python bench/env_throughput.py --data runs/data-quick [--envs 64] [--iters 3] [--json out.json]

Measured back to back in one process so both see the same (shared) CPUs:

* bound: ``mujoco.rollout`` on 2 threads stepping the same N G1 models from reference-state
  initial states, 10 physics steps of 2 ms per 50 Hz env step (PD inside the actuators), no
  Python in the loop: what the physics alone allows.
* env: ``TrackingEnv.step`` with a fixed action (physics, PD, latency queue, rewards,
  observations), no policy.
* train: the full training iteration of the ``default`` preset (``TeacherTrainer.iterate``),
  one process with 2 physics threads: ``rollout`` = physics + PD + rewards + observations +
  policy inference (the env steps/s the training log reports), ``iteration`` = that plus the
  PPO update.
* train_2ranks: the same under ``torchrun --nproc-per-node 2`` (each rank N/2 envs and one
  physics thread, gradients all-reduced): how the default run is launched on 2 cores, since
  the serial Python part of one process then overlaps the other's physics.
* dt5: the bound at a 5 ms timestep (4 substeps; a coarser step is not used for training,
  it is measured to show what it would buy), and the tracking difference it makes.

Goal (issue 7): rollout >= 60% of the 2 ms bound.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import mujoco
import numpy as np
from mujoco import rollout


def rollout_bound(env, physics_dt: float, control_steps: int) -> float:
    """Env steps/s of ``mujoco.rollout`` (2 threads) from the env's current states."""
    b = env.batch
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    models = b.models
    if abs(models[0].opt.timestep - physics_dt) > 1e-12:
        models = [_with_timestep(m, physics_dt) for m in models]
    n = len(models)
    nstate = mujoco.mj_stateSize(models[0], spec)
    x0 = np.empty((n, nstate))
    for i, d in enumerate(b.datas):
        mujoco.mj_getState(b.models[i], d, x0[i], spec)
    sub = round(0.02 / physics_dt)
    ctrl = np.stack([d.ctrl.copy() for d in b.datas])[:, None, :].repeat(sub * control_steps, 1)
    datas = [mujoco.MjData(models[0]) for _ in range(2)]
    with rollout.Rollout(nthread=2) as r:
        r.rollout(models, datas, x0, ctrl[:, :sub])  # warm the pool
        t = time.perf_counter()
        r.rollout(models, datas, x0, ctrl)
        dt = time.perf_counter() - t
    return n * control_steps / dt


def _with_timestep(m: mujoco.MjModel, dt: float) -> mujoco.MjModel:
    import copy

    m2 = copy.deepcopy(m)
    m2.opt.timestep = dt
    return m2


def env_rate(env, steps: int) -> float:
    a = np.zeros((env.n, 23))
    env.step(a)
    t = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return env.n * steps / (time.perf_counter() - t)


def dt_difference(data: str, clips: int = 4) -> dict:
    """Reference playback (zero residual, no randomization) at 2 ms vs 5 ms physics: how far
    the robot's key bodies end up from each other over the first 2 s."""
    from sim.config import G1SimConfig
    from train.envs.config import DRConfig, TrackingEnvConfig
    from train.envs.motion_lib import MotionLibrary
    from train.envs.tracking_env import TrackingEnv

    lib = MotionLibrary.from_dir(data, "test", clips)
    runs = {}
    for dt, hz in ((0.002, 500.0), (0.005, 200.0)):
        cfg = TrackingEnvConfig(
            num_envs=lib.num_clips, dr=DRConfig(enabled=False),
            sim=G1SimConfig(physics_dt=dt, lowlevel_hz=hz, latency_ms=(25.0, 25.0)),
        )  # fmt: skip
        env = TrackingEnv(cfg, lib)
        env.auto_reset = False  # a fall must not reset both runs to the same reference frame
        env.set_fixed_starts([(c, 0) for c in range(lib.num_clips)])
        env.reset()
        kp = []
        for _ in range(100):
            env.step(np.zeros((env.n, 23)))
            kp.append(env.batch.gather()["keybody_pos"])
        env.close()
        runs[dt] = np.stack(kp)
    d = np.linalg.norm(runs[0.002] - runs[0.005], axis=-1).mean(-1)  # (T, N)
    return {"keybody_diff_0.5s_m": float(d[24].mean()), "keybody_diff_2s_m": float(d[-1].mean())}


def train_rates(data: str, envs: int, iters: int) -> dict:
    from rgd.config import preset
    from train.teacher.dist import Dist
    from train.teacher.runner import TeacherTrainer

    with tempfile.TemporaryDirectory() as tmp:
        base = preset("train.teacher", "default")
        env = {**base.env.model_dump(), "num_envs": envs}
        cfg = type(base).model_validate(
            {**base.model_dump(), "data": data, "out": tmp, "env": env, "eval_every": 0}
        )
        tr = TeacherTrainer(cfg, Dist())
        tr.iterate()  # warm-up
        rows = [tr.iterate() for _ in range(iters)]
        tr.close()
    return {
        "rollout": float(np.mean([r["perf/env_steps_per_s"] for r in rows])),
        "iteration": float(np.mean([r["perf/iter_steps_per_s"] for r in rows])),
    }


def torchrun_rates(data: str, envs: int, iters: int, sets: tuple[str, ...] = ()) -> dict:
    """Rollout and iteration env steps/s of the default preset under 2 torchrun ranks;
    ``sets`` are ``--set key=value`` overrides of that preset."""
    import os
    import subprocess
    import sys

    with tempfile.TemporaryDirectory() as tmp:
        # eval_every=0: no held-out evaluation after the last timed iteration
        cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               "--nproc-per-node", "2", "-m", "rgd.cli", "train", "teacher", "--data", data,
               "--preset", "default", "--out", tmp, "--quiet", "--stage1-iters",
               str(iters + 1), "--stage2-iters", "0",
               "--set", "eval_every=0"]  # fmt: skip
        cmd += [arg for kv in sets for arg in ("--set", kv)]
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        with open(f"{tmp}/metrics.jsonl") as f:
            rows = [json.loads(x) for x in f.read().splitlines()][1:]  # skip the warm-up
    steps_per_iter = rows[0]["perf/env_steps"] / 2  # both ranks; rows[0] is iteration 2
    del envs  # the default preset's 32 envs per rank
    return {
        "rollout": float(np.mean([r["perf/env_steps_per_s"] for r in rows])),
        "iteration": float(np.mean([r["perf/iter_steps_per_s"] for r in rows])),
        "s_per_iter": float(np.median([steps_per_iter / r["perf/iter_steps_per_s"] for r in rows])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="rgd data build output (or a motion folder)")
    ap.add_argument("--envs", type=int, default=64, help="envs (one process)")
    ap.add_argument("--iters", type=int, default=3, help="training iterations measured")
    ap.add_argument("--json", dest="json_out")
    a = ap.parse_args()

    import rgd.config  # noqa: F401
    import train.teacher.config  # noqa: F401
    from train.envs.config import TrackingEnvConfig
    from train.envs.motion_lib import MotionLibrary
    from train.envs.tracking_env import TrackingEnv

    lib = MotionLibrary.from_dir(a.data, "train")
    env = TrackingEnv(TrackingEnvConfig(num_envs=a.envs, nthread=2), lib)
    res = {"envs": a.envs}
    res["bound_2ms"] = rollout_bound(env, 0.002, 50)
    res["env_only"] = env_rate(env, 50)
    env.close()
    res.update({f"train_{k}": v for k, v in train_rates(a.data, a.envs, a.iters).items()})
    two = torchrun_rates(a.data, a.envs, a.iters)
    res.update({f"train_2ranks_{k}": v for k, v in two.items()})
    env = TrackingEnv(TrackingEnvConfig(num_envs=a.envs, nthread=2), lib)
    res["bound_2ms_again"] = rollout_bound(env, 0.002, 50)
    res["bound_5ms"] = rollout_bound(env, 0.005, 50)
    env.close()
    res.update(dt_difference(a.data))
    bound = 0.5 * (res["bound_2ms"] + res["bound_2ms_again"])
    res["rollout_share_of_bound"] = res["train_rollout"] / bound
    res["rollout_2ranks_share_of_bound"] = res["train_2ranks_rollout"] / bound
    rows = [
        ("physics-only bound, mujoco.rollout 2 threads, 2 ms", f"{bound:.0f} env steps/s"),
        ("physics-only bound, 5 ms x 4 substeps", f"{res['bound_5ms']:.0f} env steps/s"),
        ("env step (physics, PD, latency, rewards, obs)", f"{res['env_only']:.0f} env steps/s"),
        ("training rollout (+ policy inference)", f"{res['train_rollout']:.0f} env steps/s"),
        ("training iteration (+ PPO update)", f"{res['train_iteration']:.0f} env steps/s"),
        ("rollout / bound (goal >= 0.60)", f"{res['rollout_share_of_bound']:.2f}"),
        ("2 torchrun ranks: rollout", f"{res['train_2ranks_rollout']:.0f} env steps/s"),
        ("2 torchrun ranks: iteration", f"{res['train_2ranks_iteration']:.0f} env steps/s"),
        ("2 ranks rollout / bound", f"{res['rollout_2ranks_share_of_bound']:.2f}"),
        ("5 ms vs 2 ms key-body drift after 2 s", f"{res['keybody_diff_2s_m']:.3f} m"),
    ]
    for k, v in rows:
        print(f"{k:<55} {v}")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
