"""Quick-mode artifacts and data, and the Markdown helpers of the comparison commands."""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import time
from pathlib import Path

QUICK_FAMILIES = ("squat", "wave_right")


def quick_artifact(out: Path, student: str, seed: int = 0) -> str:
    """An untrained quick-size artifact with a ``student`` student (the real export code);
    reused when ``out`` already holds one of that kind."""
    from policies.export import export_random
    from policies.manifest import ArtifactError, read_manifest

    try:
        if read_manifest(out).student.kind == student:
            return str(out)
    except (ArtifactError, OSError):
        pass
    export_random(out, seed=seed, name=f"random-quick-{student}", preset="quick", student=student)
    return str(out)


def quick_data(out: Path, families: tuple[str, ...] = QUICK_FAMILIES) -> str:
    """A tiny data folder as ``rgd data build`` writes it: rgd-synth clips of ``families``
    (3 per family: train, val, test), retargeted with ``fast``; reused when present."""
    if (out / "g1" / "test.txt").is_file():
        return str(out)
    from train.data.build import DataBuildConfig, run_data_build
    from train.retarget.config import ProcessConfig

    run_data_build(
        DataBuildConfig(out=str(out), synth_preset="quick", families=families,
                        clips_per_family=3, process=ProcessConfig(workers=1))
    )  # fmt: skip
    return str(out)


def machine() -> str:
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        import torch

        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    except Exception:
        gpu = "no GPU"
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    name = " ".join(x for x in (platform.machine(), cpu or platform.processor()) if x)
    return f"{name}, {cpus} cpus, {gpu}"


def commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, cwd=Path(__file__).resolve().parent)  # fmt: skip
        dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True,
                               timeout=5, cwd=Path(__file__).resolve().parent)  # fmt: skip
        c = out.stdout.strip() or "unknown"
        return c + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def fmt(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def md_table(header: list[str], rows: list[list]) -> str:
    """A GitHub Markdown table (cells through ``fmt``)."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def clean(x):
    """JSON-safe copy: non-finite floats become None, tuples lists, numpy scalars floats."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [clean(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, str):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(res: dict, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(clean(res), indent=1, allow_nan=False, default=str) + "\n")
    return p


def finish_report(res: dict, cfg, t_start: float, markdown) -> dict:
    """Add the Markdown and the wall time, write ``cfg.json_path`` / ``cfg.markdown`` if set."""
    res["markdown"] = markdown(res)
    res["wall_s"] = round(time.monotonic() - t_start, 1)
    if cfg.json_path:
        write_json(res, cfg.json_path)
    if cfg.markdown:
        Path(cfg.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.markdown).write_text(res["markdown"] + "\n")
    return res


def headline(res: dict) -> dict:
    """success / e_mpjpe / e_mpkpe / clips of an ``rgd eval tracking`` result."""
    return {k: res.get(k) for k in ("clips", "success", "e_mpjpe", "e_mpkpe")}
