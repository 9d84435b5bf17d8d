"""``rgd eval pipeline``: the latent ("implicit", retargeting-free) pipeline vs the explicit one.

For the first N clips of a split, each clip's caption and duration is one prompt (what
``rgd prompt "CAPTION" --duration T`` sends). Per pipeline:

* time cost in-process: the daemon's own ``rgd.daemon.pipeline.PromptPipeline`` after one
  warm-up prompt (as the daemon's idle prompt warms it), text-encoder cache cleared per
  prompt; stages text encoding, generation, decoding, retargeting (to the first chunk), then
  one student inference: their sum is the time to the first action, measured around it too
  (``other`` is the difference). Full motion: every stage to the end.
* tracking in-process: ``train.eval_tracking`` on the batched environment; the explicit
  student tracks the reference its pipeline made from the caption (``reference=pipeline``).
* through LCM (``rgd sim`` + ``rgd serve --pipeline latent|explicit``): the same prompts via
  ``rgd eval tracking --through-lcm``; from the session logs, the ``started`` event's time
  since the prompt (prompt -> first action on the robot) and its stage timings, and the
  ``finished`` event's (the whole motion); ``other`` is queueing, inter-process transfer and
  the wait for the next control tick.

``time_cost_s`` is prompt -> first action (through LCM when run, else in-process), the
paper's "time cost" (prompt to motion on the robot).
"""

from __future__ import annotations

import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from train.compare.common import (
    commit,
    finish_report,
    fmt,
    headline,
    machine,
    md_table,
    quick_artifact,
    quick_data,
)
from train.compare.config import EvalPipelineConfig

STAGES = ("text", "generate", "decode", "retarget")
NAMES = {"implicit": "latent", "explicit": "explicit"}


def prompts_of(data: str, split: str, n: int) -> list[tuple[str, float]]:
    """(caption, duration) of the first ``n`` clips of ``split``."""
    from sim.g1_motion import G1Motion
    from train.envs.motion_lib import motion_paths
    from train.student.latents import clip_prompt

    return [clip_prompt(G1Motion.load(p)) for p in motion_paths(data, split)[:n]]


def time_in_process(
    art_dir: str, pipeline: str, prompts: list[tuple[str, float]], cfg: EvalPipelineConfig
) -> list[dict]:
    """Per prompt: stage timings [ms] to the first action and for the full motion, and the
    wall-clock times measured around them."""
    import torch

    from policies.artifact import load_artifact
    from policies.observation import HISTORY_DIM
    from rgd.daemon.pipeline import PromptPipeline

    torch.set_num_threads(1)  # as in the daemon's processes
    art = load_artifact(art_dir)
    pipe = PromptPipeline(art, pipeline, cfg.retarget)
    hist = np.zeros(HISTORY_DIM, np.float32)
    pipe.run("stand still", 2.0, cfg.seed)  # the daemon's idle prompt warms the same caches
    out = []
    for k, (text, dur) in enumerate(prompts):
        art.generator.encoder.clear_cache()
        first: dict | None = None
        st: dict = {}
        t0 = time.perf_counter()
        for rows, st in pipe.stream(text, dur, cfg.seed + k):
            if first is None:
                ts = time.perf_counter()
                art.student.act(hist, rows[0])
                te = time.perf_counter()
                first = {**st, "student": (te - ts) * 1e3, "wall": (te - t0) * 1e3}
        t1 = time.perf_counter()
        full = {**st, "wall": (t1 - t0) * 1e3 - first["student"]}
        first["other"] = first["wall"] - sum(first[s] for s in (*STAGES, "student"))
        full["other"] = full["wall"] - sum(full[s] for s in STAGES)
        out.append({"text": text, "duration_s": dur, "first": first, "full": full})
    return out


def lcm_timings(log_root: Path) -> list[dict]:
    """Per prompt, from the session logs: the ``started`` event (prompt -> first action and
    the stage timings up to it) and the ``finished`` one (the whole motion) [ms]."""
    from rgd import protocol
    from rgd.daemon.replay import read_log

    out = []
    for log in sorted(log_root.glob("session_*/rgd-*.lcmlog")):
        events = read_log(log).of(protocol.PROMPT_EVENT)
        by_id: dict[str, dict] = {}
        for e in events:
            by_id.setdefault(e.id, {})[e.kind] = e
        for pid, kinds in by_id.items():
            st, fin = kinds.get(2), kinds.get(3) or kinds.get(4)
            if st is None:
                continue
            first = {"text": st.text_ms, "generate": st.generate_ms, "decode": st.decode_ms,
                     "retarget": st.retarget_ms, "wall": st.since_prompt_ms}  # fmt: skip
            first["other"] = first["wall"] - sum(first[s] for s in STAGES)
            row = {"id": pid, "pipeline": st.pipeline, "first": first, "full": None}
            if fin is not None and fin.full_latent_ms > 0:
                full = {"text": fin.text_ms, "generate": fin.generate_ms, "decode": fin.decode_ms,
                        "retarget": fin.retarget_ms, "wall": fin.full_latent_ms}  # fmt: skip
                full["other"] = full["wall"] - sum(full[s] for s in STAGES)
                row["full"] = full
            out.append(row)
    return out


def mean_stages(rows: list[dict], which: str) -> dict[str, float | None]:
    """Mean of each stage over the prompts, in seconds."""
    vals = [r[which] for r in rows if r.get(which)]
    if not vals:
        return {}
    keys = [k for k in vals[0] if isinstance(vals[0][k], int | float)]
    return {k: float(np.mean([v[k] for v in vals])) / 1e3 for k in keys}


def _tracking(art_dir: str, data: str, cfg: EvalPipelineConfig, lcm: bool, log_dir: Path):
    from train.eval_tracking.config import EvalTrackingConfig
    from train.eval_tracking.runner import run_eval_tracking

    tc = EvalTrackingConfig(
        artifacts=art_dir, data=data, split=cfg.split, clips=cfg.prompts, through_lcm=lcm,
        reference="pipeline", retarget=cfg.retarget, seed=cfg.seed, lcm_url=cfg.lcm_url,
        gantry=cfg.gantry, log_dir=str(log_dir) if lcm else None, timeout_s=cfg.timeout_s,
    )  # fmt: skip
    return run_eval_tracking(tc)


def run_eval_pipeline(cfg: EvalPipelineConfig, echo=lambda m: None) -> dict:
    t_start = time.monotonic()
    tmp = None
    if cfg.work_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="rgd-evalpipe-")
    work = Path(cfg.work_dir or tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    try:
        arts = {"implicit": cfg.latent_artifacts, "explicit": cfg.explicit_artifacts}
        data = cfg.data
        if not cfg.quick and (data is None or None in arts.values()):
            raise FileNotFoundError(
                "pass --data, --latent-artifacts and --explicit-artifacts (or --quick)"
            )
        if data is None:
            echo("quick: building a tiny data folder ...")
            data = quick_data(work / "data")
        for name, kind in (("implicit", "diffusion"), ("explicit", "explicit")):
            if arts[name] is None:
                echo(f"quick: an untrained {kind} artifact in {work / f'artifact_{name}'} ...")
                arts[name] = quick_artifact(work / f"artifact_{name}", kind, cfg.seed)
        _check_kinds(arts)
        prompts = prompts_of(data, cfg.split, cfg.prompts)
        res: dict = {}
        for name in ("implicit", "explicit"):
            res[name] = _one(name, arts[name], data, prompts, cfg, work, echo)
        return _finish(res, cfg, data, prompts, t_start)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _check_kinds(arts: dict) -> None:
    from policies.manifest import read_manifest
    from rgd.daemon.server import pipeline_mismatch

    for name, art in arts.items():
        why = pipeline_mismatch(NAMES[name], read_manifest(Path(art)))
        if why:
            raise ValueError(f"{art} cannot run the {NAMES[name]} pipeline: {why}")


def _one(name, art_dir, data, prompts, cfg: EvalPipelineConfig, work: Path, echo) -> dict:
    pipe = NAMES[name]
    echo(f"{name} ({pipe}): time cost in-process, {len(prompts)} prompts ...")
    t_in = time_in_process(art_dir, pipe, prompts, cfg)
    echo(f"{name} ({pipe}): tracking in-process ...")
    tr_in = _tracking(art_dir, data, cfg, False, work)
    out = {
        "pipeline": pipe,
        "artifact": art_dir,
        "retarget": cfg.retarget if pipe == "explicit" else None,
        "stages_s": {"in_process": mean_stages(t_in, "first")},
        "stages_full_s": {"in_process": mean_stages(t_in, "full")},
        "per_prompt": {"in_process": t_in},
        "tracking": {"in_process": headline(tr_in)},
    }
    if cfg.through_lcm:
        echo(f"{name} ({pipe}): through LCM (rgd sim + rgd serve --pipeline {pipe}) ...")
        log_dir = work / f"lcm_{name}"
        tr_lcm = _tracking(art_dir, data, cfg, True, log_dir)
        t_lcm = lcm_timings(log_dir)
        out["stages_s"]["through_lcm"] = mean_stages(t_lcm, "first")
        out["stages_full_s"]["through_lcm"] = mean_stages(t_lcm, "full")
        out["per_prompt"]["through_lcm"] = t_lcm
        out["tracking"]["through_lcm"] = headline(tr_lcm)
        out["not_run"] = tr_lcm.get("not_run", {})
    lcm_ran = cfg.through_lcm and out["stages_s"].get("through_lcm")
    where = "through_lcm" if lcm_ran else "in_process"
    out["time_cost_from"] = where
    out["time_cost_s"] = out["stages_s"][where].get("wall")
    out["full_motion_s"] = out["stages_full_s"][where].get("wall")
    track = out["tracking"]["through_lcm" if cfg.through_lcm else "in_process"]
    out.update({k: track.get(k) for k in ("success", "e_mpjpe", "e_mpkpe")})
    return out


def _ratio(a, b):
    return a / b if a is not None and b else None


def _finish(res: dict, cfg: EvalPipelineConfig, data: str, prompts, t_start: float) -> dict:
    imp, exp = res["implicit"], res["explicit"]
    res.update(
        speedup_first_action=_ratio(exp["time_cost_s"], imp["time_cost_s"]),
        speedup_full_motion=_ratio(exp["full_motion_s"], imp["full_motion_s"]),
        prompts=[{"text": t, "duration_s": d} for t, d in prompts],
        data=data,
        machine=machine(),
        commit=commit(),
        command="rgd eval " + " ".join(shlex.quote(a) for a in sys.argv[2:])
        if len(sys.argv) > 2 and sys.argv[1] == "eval"
        else None,
        config=cfg.model_dump(mode="json"),
    )
    return finish_report(res, cfg, t_start, markdown)


def markdown(res: dict) -> str:
    """The paper's Table 3 shape: Explicit vs Implicit, time cost per stage, tracking."""
    header = ["Pipeline", "Where", "Text enc. [s]", "Generation [s]", "Decoding [s]",
              "Retargeting [s]", "Other [s]", "First action [s]", "Full motion [s]",
              "Succ. ↑", "E_mpjpe [rad] ↓", "E_mpkpe [m] ↓"]  # fmt: skip
    rows = []
    for name, label in (("explicit", "Explicit"), ("implicit", "Implicit (latent)")):
        r = res[name]
        for where, wlabel in (("in_process", "in-process"), ("through_lcm", "through LCM")):
            st = r["stages_s"].get(where)
            if st is None:
                continue
            full = r["stages_full_s"].get(where) or {}
            tr = r["tracking"].get(where, {})
            other = st.get("other", 0.0) + st.get("student", 0.0)
            rows.append([label, wlabel, st.get("text"), st.get("generate"), st.get("decode"),
                         st.get("retarget"), other, st.get("wall"), full.get("wall"),
                         tr.get("success"), tr.get("e_mpjpe"), tr.get("e_mpkpe")])  # fmt: skip
    t = md_table(header, rows)
    sp = res.get("speedup_first_action")
    sf = res.get("speedup_full_motion")
    t += (
        f"\n\nImplicit vs explicit, prompt -> first action: {fmt(sp, 2)}x faster; "
        f"prompt -> full motion: {fmt(sf, 2)}x faster "
        f"({res['explicit'].get('time_cost_from', '').replace('_', ' ')})."
    )
    return t
