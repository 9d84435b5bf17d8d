"""``run_eval_teacher``: a teacher checkpoint on held-out clips, overall and per family.

By default the clips run on ``rgd sim``'s physics (2 ms, 500 Hz PD), whatever the teacher
trained on: a teacher trained on coarser physics for throughput is measured on the robot the
daemon drives. The environment is otherwise the run's own, made deterministic as the
in-training evaluation makes it (``train.teacher.evaluate.eval_env_config``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from sim.config import format_latency_ms
from train.envs.config import TrackingEnvConfig, on_physics
from train.envs.motion_lib import MotionLibrary
from train.eval_tracking.config import EvalTeacherConfig
from train.eval_tracking.report import (
    aggregate,
    best_and_worst,
    render_record,
    write_json,
)
from train.metrics.tracking import record_metrics
from train.teacher.checkpoint import load_teacher
from train.teacher.evaluate import eval_latency, record_clips, teacher_act


def run_config(teacher: str | Path) -> dict:
    """The ``config.json`` of the teacher run a path belongs to (the folder, or the folder
    above ``teacher.pt`` or ``checkpoints/``); {} if there is none."""
    p = Path(teacher)
    for d in (p, p.parent, p.parent.parent):
        f = d / "config.json"
        if f.is_file():
            cfg = json.loads(f.read_text())
            if isinstance(cfg, dict) and "ppo" in cfg:  # a teacher run's
                return cfg
    return {}


def env_for(env: dict | None, physics: str) -> TrackingEnvConfig:
    """The run's environment, on rgd sim's physics (``sim``) or on its own (``run``)."""
    return on_physics(TrackingEnvConfig.model_validate(env or {}), physics)


def run_eval_teacher(cfg: EvalTeacherConfig, echo=lambda m: None) -> dict:
    t0 = time.monotonic()
    policy, env = load_teacher(cfg.teacher)
    data = cfg.data or run_config(cfg.teacher).get("data")
    if not data:
        raise FileNotFoundError(f"{cfg.teacher}: no run config.json names the data; pass --data")
    lib = MotionLibrary.from_dir(data, cfg.split, cfg.clips, families=cfg.families)
    env_cfg = env_for(env, cfg.physics)
    latency = eval_latency(cfg.latency_ms)
    echo(
        f"tracking {lib.num_clips} clips with the teacher, physics "
        f"{env_cfg.sim.physics_dt * 1e3:g} ms / {env_cfg.sim.lowlevel_hz:g} Hz, latency "
        f"{format_latency_ms(latency)} ms"
    )
    records = record_clips(
        teacher_act(policy), lib, env_cfg, list(range(lib.num_clips)), latency_ms=latency
    )
    clips = [record_metrics(lib.names[c], records[c]) for c in range(lib.num_clips)]
    res = {
        **aggregate(clips, lib.families),
        "mode": "teacher", "teacher": str(cfg.teacher), "data": str(data), "split": cfg.split,
        "only_families": list(cfg.families),
        "physics_dt": env_cfg.sim.physics_dt, "lowlevel_hz": env_cfg.sim.lowlevel_hz,
        "latency_ms": list(latency),
        "config": cfg.model_dump(mode="json"),
    }  # fmt: skip
    if cfg.video_dir:
        b, w = best_and_worst(clips)
        res["videos"] = {
            tag: str(render_record(records[c], Path(cfg.video_dir) / f"{tag}_{lib.names[c]}.mp4"))
            for tag, c in (("best", b), ("worst", w))
        }
    res["wall_s"] = round(time.monotonic() - t0, 1)
    if cfg.json_path:
        write_json(res, cfg.json_path)
    return res
