"""``run_eval_tracking``: load the artifact and the clips, track them in-process or through
LCM, aggregate (overall and per family), write JSON and the videos of the best and worst
clip."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from policies.manifest import read_manifest
from train.eval_tracking.config import EvalTrackingConfig
from train.eval_tracking.report import (
    aggregate,
    best_and_worst,
    failed_clip,
    render_record,
    write_json,
)
from train.metrics.tracking import record_metrics
from train.student.latents import tracked_clips


def resolve_data(cfg: EvalTrackingConfig) -> str:
    """``--data``, else the data folder recorded in the artifact's training config."""
    if cfg.data:
        return cfg.data
    tc = read_manifest(Path(cfg.artifacts)).training_config
    data = (tc.get("student") or {}).get("data") if isinstance(tc.get("student"), dict) else None
    if not data:
        raise FileNotFoundError(
            f"{cfg.artifacts}: the manifest names no training data; pass --data"
        )
    return str(data)


def run_eval_tracking(cfg: EvalTrackingConfig, echo=lambda m: None) -> dict:
    t0 = time.monotonic()
    data = resolve_data(cfg)
    lib, motions = tracked_clips(data, cfg.split, cfg.clips, cfg.families)
    manifest = read_manifest(Path(cfg.artifacts))
    missing: dict[int, str] = {}
    host = None
    if cfg.through_lcm:
        from train.eval_tracking.lcm_stack import run_through_lcm

        tmp = None if cfg.log_dir else tempfile.TemporaryDirectory(prefix="rgd-evaltrack-")
        root = Path(cfg.log_dir or tmp.name)
        try:
            records, missing, host = run_through_lcm(lib, motions, cfg, root, echo)
        finally:
            if tmp is not None:
                tmp.cleanup()
        mode = "through_lcm"
    else:
        from policies.artifact import load_artifact
        from train.eval_tracking.inprocess import run_inprocess

        latent = manifest.student.condition == "latent" and cfg.latents == "generate"
        pipe = manifest.student.condition == "reference" and cfg.reference == "pipeline"
        art = load_artifact(cfg.artifacts, load_generator=latent or pipe)
        echo(f"tracking {lib.num_clips} clips in-process")
        records = run_inprocess(art, lib, motions, cfg, data)
        mode = "in_process"
    clips = [
        record_metrics(lib.names[c], records[c]) if c in records
        else failed_clip(lib.names[c], int(lib.length[c]))
        for c in range(lib.num_clips)
    ]  # fmt: skip
    res = {
        **aggregate(clips, lib.families),
        "mode": mode, "artifact": str(cfg.artifacts), "artifact_name": manifest.name,
        "student": manifest.student.kind, "condition": manifest.student.condition,
        "latents": "generate" if cfg.through_lcm else cfg.latents,
        "reference": (
            None if manifest.student.condition != "reference"
            else "pipeline" if cfg.through_lcm else cfg.reference
        ),
        "data": data, "split": cfg.split, "only_families": list(cfg.families),
        "not_run": {lib.names[c]: r for c, r in missing.items()},
        "config": cfg.model_dump(mode="json"),
    }  # fmt: skip
    if host is not None:
        res["host"] = host
    if cfg.video_dir and records:
        ran = [c for c in range(lib.num_clips) if c in records]
        b, w = best_and_worst([clips[c] for c in ran])
        vids = {}
        for tag, c in (("best", ran[b]), ("worst", ran[w])):
            p = Path(cfg.video_dir) / f"{tag}_{lib.names[c]}.mp4"
            vids[tag] = str(render_record(records[c], p))
        res["videos"] = vids
    res["wall_s"] = round(time.monotonic() - t0, 1)
    if cfg.json_path:
        write_json(res, cfg.json_path)
    return res
