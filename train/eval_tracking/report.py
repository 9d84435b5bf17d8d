"""Aggregation, the table, the JSON and the videos of ``rgd eval tracking``.

A *record* is one tracked clip: per-frame arrays of the robot and of its reference, aligned
frame by frame (``q``, ``q_ref`` (T, 23); ``kp``, ``kp_ref`` (T, 12, 3); ``root``,
``root_ref`` (T, 3); ``quat``, ``quat_ref`` (T, 4); and the commanded targets ``q_des``
(T - 1, 23)), as ``train.teacher.evaluate.record_clips`` returns them. Metrics are
``train.metrics.tracking`` on those arrays.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rgd.machine_probe import steal_is_noisy
from sim.geometry import quat_mul, rpy
from train.metrics.tracking import ClipMetrics, summarize

HEADLINE = ("clips", "success", "e_mpjpe", "e_mpkpe")


def failed_clip(name: str, frames: int) -> ClipMetrics:
    """A clip that never ran (e.g. its prompt was rejected): a failure with no errors."""
    nan = float("nan")
    return ClipMetrics(name, False, nan, nan, nan, frames, 0)


def align_reference(r: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Move the reference so that its first frame's pelvis (x, y) and heading are the
    robot's at the motion start (heights stay): a prompt starts wherever the robot stands."""
    yaw = rpy(r["quat"][0])[2] - rpy(r["quat_ref"][0])[2]
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    o_ref = r["root_ref"][0] * np.array([1.0, 1.0, 0.0])
    o = r["root"][0] * np.array([1.0, 1.0, 0.0])
    move = lambda p: (p - o_ref) @ rz.T + o  # noqa: E731
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    quat = quat_mul(np.broadcast_to(qz, r["quat_ref"].shape), r["quat_ref"])
    return {**r, "root_ref": move(r["root_ref"]), "kp_ref": move(r["kp_ref"]), "quat_ref": quat}


def _clean(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def summary(clips: list[ClipMetrics]) -> dict:
    """``summarize``, with errors averaged over the clips that ran (a clip that never ran
    counts as a failure but has no errors)."""
    out = summarize(clips)
    for k in ("e_mpjpe", "e_mpkpe", "e_mpkpe_global"):
        for key, sel in ((k, clips), (f"{k}_success", [c for c in clips if c.success])):
            v = [getattr(c, k) for c in sel if math.isfinite(getattr(c, k))]
            out[key] = float(np.mean(v)) if v else None
    return out


def aggregate(clips: list[ClipMetrics], families: list[str]) -> dict:
    """Overall and per-family summaries (``summarize``) plus per-clip rows."""
    if len(clips) != len(families):
        raise ValueError("one family per clip")
    by_fam: dict[str, list[ClipMetrics]] = {}
    for c, f in zip(clips, families, strict=True):
        by_fam.setdefault(f, []).append(c)
    return {
        **summary(clips),
        "families": {f: summary(cs) for f, cs in sorted(by_fam.items())},
        "per_clip": [
            _clean({**c.to_dict(), "family": f, "tracked": c.tracked})
            for c, f in zip(clips, families, strict=True)
        ],  # fmt: skip
    }


def best_and_worst(clips: list[ClipMetrics]) -> tuple[int, int]:
    """Indices of the best and the worst clip: successes first, then longest tracked, then
    the smallest E_mpkpe."""

    def key(i: int):
        c = clips[i]
        e = c.e_mpkpe if math.isfinite(c.e_mpkpe) else float("inf")
        return (not c.success, -c.tracked, e)

    order = sorted(range(len(clips)), key=key)
    return order[0], order[-1]


def table(res: dict, title: str):
    """A rich table: all clips, then one row per family."""
    from rich.table import Table

    t = Table(title=title)
    cols = ("set", "clips", "success", "E_mpjpe [rad]", "E_mpkpe [m]", "tracked",
            "jerk [rad/tick²]")  # fmt: skip
    for col in cols:
        t.add_column(col, justify="left" if col == "set" else "right")

    def row(name: str, s: dict, style: str | None = None) -> None:
        f = lambda k, p=3: "n/a" if s.get(k) is None else f"{s[k]:.{p}f}"  # noqa: E731
        t.add_row(name, str(s.get("clips", 0)), f("success"), f("e_mpjpe"), f("e_mpkpe"),
                  f("tracked"), f("action_jerk", 4), style=style)  # fmt: skip

    row("all", res, "bold")
    for fam, s in res["families"].items():
        row(fam, s)
    return t


def host_line(host: dict | None) -> str | None:
    """One line on the machine's conditions during a through-LCM run, with a warning when
    they make the figures incomparable with a quiet machine's."""
    if not host:
        return None
    steal, missed = host.get("cpu_steal_pct"), host.get("daemon_missed_deadlines", 0)
    parts = [f"CPU steal {steal:g} %" if steal is not None else "CPU steal unknown",
             f"daemon missed {missed} of {host.get('daemon_ticks', 0)} deadlines"]  # fmt: skip
    busy = steal_is_noisy(steal) or missed > 0
    note = " (a busy host: not comparable with a quiet machine's figures)" if busy else ""
    return "host: " + ", ".join(parts) + note


def write_json(res: dict, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(res, indent=1, allow_nan=False) + "\n")
    return p


def render_record(r: dict[str, np.ndarray], out: str | Path, fps: float = 25.0) -> Path:
    """MP4: the robot (left) and its reference (right), side by side, kinematically."""
    import mujoco

    from sim.g1_model import build_g1_model, index_model
    from sim.render import Renderer, VideoWriter

    model = build_g1_model()
    data = mujoco.MjData(model)
    idx = index_model(model)
    every = max(1, round(50.0 / fps))
    with Renderer(model, 320, 240) as ren, VideoWriter(out, fps=50.0 / every) as v:
        for k in range(0, len(r["q"]), every):
            frames = []
            for root, quat, q in (("root", "quat", "q"), ("root_ref", "quat_ref", "q_ref")):
                data.qpos[0:3], data.qpos[3:7] = r[root][k], r[quat][k]
                data.qpos[idx.qpos_adr] = r[q][k]
                mujoco.mj_forward(model, data)
                frames.append(ren.frame(data))
            v.add(np.concatenate(frames, axis=1))
    return Path(out)
