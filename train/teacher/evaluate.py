"""Track clips from their first frame with a policy and measure it (success, E_mpjpe,
E_mpkpe; ``train.metrics.tracking``), and the error-based motion filter built on that.

Evaluation runs the same ``TrackingEnv`` without randomization, with the ``rgd sim`` latency
(18-30 ms) and no early termination, one clip per environment, recording the robot and the
reference every frame. ``act`` maps the environment to absolute joint targets, so the teacher
(``teacher_act``) and later the student evaluate through the same code.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from policies.teacher import TeacherActorCritic
from sim.config import G1SimConfig
from sim.g1_facts import NUM_JOINTS
from train.envs.config import AssistConfig, DRConfig, TerminationConfig, TrackingEnvConfig
from train.envs.motion_lib import MotionLibrary
from train.envs.tracking_env import TrackingEnv
from train.metrics.tracking import ClipMetrics, record_metrics
from train.teacher.config import FilterConfig

Act = Callable[[TrackingEnv], np.ndarray]
LOWER_KEYBODIES = list(range(6))  # hips, knees, ankles (KEY_BODIES order)
LOWER_JOINTS = list(range(12))  # the two legs (JOINT_ORDER)


def eval_latency(latency_ms: tuple[float, float] | None = None) -> tuple[float, float]:
    """The command latency an evaluation runs at [ms]: ``latency_ms``, or ``rgd sim``'s."""
    return G1SimConfig().latency_ms if latency_ms is None else latency_ms


def eval_env_config(
    cfg: TrackingEnvConfig, num_envs: int, latency_ms: tuple[float, float] | None = None
) -> TrackingEnvConfig:
    """``cfg`` made deterministic: no randomization, no early ends, the ``rgd sim`` latency
    (or ``latency_ms``: what a teacher makes of a clip with less or more delay)."""
    sim = G1SimConfig(**{**cfg.sim.model_dump(), "latency_ms": eval_latency(latency_ms)})
    return TrackingEnvConfig.model_validate(
        {
            **cfg.model_dump(),
            "num_envs": num_envs,
            "sim": sim.model_dump(),
            "dr": DRConfig(enabled=False).model_dump(),
            "assist": AssistConfig().model_dump(),  # never measured with the guide
            "termination": TerminationConfig(
                start_m=10.0,
                end_m=10.0,
                schedule="fixed",
                min_height_m=0.0,
                max_drop_m=None,
                max_tilt_rad=None,
            ).model_dump(),
            "max_episode_s": 1e6,
        }
    )


def teacher_act(policy: TeacherActorCritic) -> Act:
    """The teacher's deterministic action (its mean) as joint targets."""

    def act(env: TrackingEnv) -> np.ndarray:
        with torch.no_grad():
            a = policy.action_mean(torch.as_tensor(env.obs)).double().numpy()
        return env.teacher_targets(a)

    return act


def record_clips(
    act: Act,
    lib: MotionLibrary,
    cfg: TrackingEnvConfig,
    clips: list[int],
    max_envs: int = 64,
    latency_ms: tuple[float, float] | None = None,
) -> dict[int, dict[str, np.ndarray]]:
    """Track each clip once from frame 0 (``eval_env_config``'s environment); per clip the
    per-frame robot and reference arrays (frame 0 is the initial state), and the targets
    ``act`` commanded (``q_des``, one row fewer)."""
    out: dict[int, dict[str, np.ndarray]] = {}
    for lo in range(0, len(clips), max_envs):
        wave = clips[lo : lo + max_envs]
        env = TrackingEnv(eval_env_config(cfg, len(wave), latency_ms), lib)
        try:
            env.set_fixed_starts([(c, 0) for c in wave])
            env.reset()
            env.auto_reset = False  # the clip's last frame is recorded, not the next reset
            out.update(_record_wave(act, env, wave))
        finally:
            env.close()
    return out


def _snapshot(env: TrackingEnv) -> dict[str, np.ndarray]:
    s, r, ix = env.batch.gather(), env.ref(0), env.batch.idx
    return {
        "q": s["qpos"][:, ix.qpos_adr], "q_ref": r["q"], "kp": s["keybody_pos"],
        "kp_ref": r["keybody"], "root": s["qpos"][:, 0:3], "root_ref": r["root_pos"],
        "quat": s["qpos"][:, 3:7], "quat_ref": r["root_quat"],
    }  # fmt: skip


def _record_wave(act: Act, env: TrackingEnv, wave: list[int]) -> dict[int, dict]:
    lengths = env.lib.length[wave]
    frames: list[dict[str, np.ndarray]] = [_snapshot(env)]
    targets: list[np.ndarray] = []
    for _ in range(int(lengths.max()) - 1):
        q_des = np.asarray(act(env), np.float64)
        env.step_targets(q_des)
        targets.append(q_des)
        frames.append(_snapshot(env))
    out = {}
    for i, c in enumerate(wave):
        n = int(lengths[i])
        out[c] = {k: np.stack([f[k][i] for f in frames[:n]]) for k in frames[0]}
        out[c]["q_des"] = np.array([q[i] for q in targets[: n - 1]]).reshape(n - 1, NUM_JOINTS)
    return out


def evaluate(
    act: Act,
    lib: MotionLibrary,
    cfg: TrackingEnvConfig,
    clips: list[int] | None = None,
    latency_ms: tuple[float, float] | None = None,
) -> list[ClipMetrics]:
    """Tracking metrics of ``clips`` (default all) of ``lib`` (``record_clips``'s run)."""
    clips = list(range(lib.num_clips)) if clips is None else clips
    rec = record_clips(act, lib, cfg, clips, latency_ms=latency_ms)
    return [record_metrics(lib.names[c], r) for c, r in rec.items()]


def filter_errors(
    act: Act, lib: MotionLibrary, cfg: TrackingEnvConfig, fcfg: FilterConfig
) -> list[dict]:
    """Per clip: E_key (lower-body key points, m), E_dof (leg joints, rad) and
    ``e = alpha E_key + beta E_dof``; ``kept`` when ``e <= threshold``."""
    rec = record_clips(act, lib, cfg, list(range(lib.num_clips)))
    rows = []
    for c, r in rec.items():
        e_key = float(
            np.linalg.norm(
                r["kp"][:, LOWER_KEYBODIES] - r["kp_ref"][:, LOWER_KEYBODIES], axis=-1
            ).mean()
        )
        e_dof = float(np.abs(r["q"][:, LOWER_JOINTS] - r["q_ref"][:, LOWER_JOINTS]).mean())
        e = fcfg.alpha * e_key + fcfg.beta * e_dof
        rows.append({"clip": lib.names[c], "family": lib.families[c], "e_key": e_key,
                     "e_dof": e_dof, "e": e, "kept": bool(e <= fcfg.threshold)})  # fmt: skip
    return rows
