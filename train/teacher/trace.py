"""One clip tracked by a teacher, frame by frame: where the pelvis and the feet are against
the reference, so a failure can be read (it fell behind, it never lifted a foot, it tipped).

python -m train.teacher.trace --teacher runs/NAME --data DIR --clip walk_forward_00000
    [--split test] [--zero-residual] [--latency 18:30] [--every 10] [--plot trace.png]
    [--json trace.json]

The run is ``rgd eval teacher``'s: from the clip's first frame on rgd sim's physics, no
randomization, the ``rgd sim`` latency (or ``--latency``), no early end.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim.config import check_latency_ms, format_latency_ms, parse_latency_ms
from train.envs.rewards import FEET

COLUMNS = ("t_s", "pelvis_x", "pelvis_x_ref", "pelvis_y", "pelvis_y_ref", "pelvis_z",
           "pelvis_z_ref", "lfoot_z", "lfoot_z_ref", "rfoot_z", "rfoot_z_ref", "lfoot_err",
           "rfoot_err")  # fmt: skip


def trace_rows(rec: dict[str, np.ndarray], fps: float) -> dict[str, np.ndarray]:
    """Per-frame columns (``COLUMNS``) of one recorded clip (``evaluate.record_clips``)."""
    root, root_ref = rec["root"], rec["root_ref"]
    feet, feet_ref = rec["kp"][:, list(FEET)], rec["kp_ref"][:, list(FEET)]
    err = np.linalg.norm(feet - feet_ref, axis=-1)
    cols = [np.arange(len(root)) / fps, root[:, 0], root_ref[:, 0], root[:, 1], root_ref[:, 1],
            root[:, 2], root_ref[:, 2], feet[:, 0, 2], feet_ref[:, 0, 2], feet[:, 1, 2],
            feet_ref[:, 1, 2], err[:, 0], err[:, 1]]  # fmt: skip
    return dict(zip(COLUMNS, cols, strict=True))


def up_frames(rows: dict[str, np.ndarray], fallen_m: float = 0.25) -> int:
    """Frames before the robot's pelvis first drops ``fallen_m`` below the reference's (all
    of them if it never does)."""
    down = np.flatnonzero(rows["pelvis_z"] < rows["pelvis_z_ref"] - fallen_m)
    return int(down[0]) if len(down) else len(rows["t_s"])


def foot_lift(rows: dict[str, np.ndarray]) -> dict[str, float]:
    """How far each foot rose above its lowest point, robot and reference [m], while the
    robot is up (``up_frames``): a reference that steps with a robot whose feet stay down is
    a policy that shuffles."""
    n = up_frames(rows)
    out = {"up_s": float(rows["t_s"][min(n, len(rows["t_s"]) - 1)])}
    for side in ("lfoot", "rfoot"):
        for who, key in (("robot", f"{side}_z"), ("ref", f"{side}_z_ref")):
            z = rows[key][: max(n, 1)]
            out[f"{side}_lift_{who}_m"] = float(z.max() - z.min())
    return out


def step_times(rows: dict[str, np.ndarray], lift_m: float = 0.03) -> dict[str, list[float]]:
    """When each foot leaves the floor [s], robot and reference, while the robot is up
    (``up_frames``): a step is the foot rising ``lift_m`` above its lowest point. A robot
    whose list lacks the reference's first entry skipped the step from standing."""
    n = max(up_frames(rows), 1)
    out = {}
    for side in ("lfoot", "rfoot"):
        for who, key in (("robot", f"{side}_z"), ("ref", f"{side}_z_ref")):
            z = rows[key][:n]
            up = z > z.min() + lift_m
            starts = np.flatnonzero(up[1:] & ~up[:-1]) + 1
            out[f"{side}_steps_{who}_s"] = [round(float(t), 3) for t in rows["t_s"][starts]]
    return out


def table(rows: dict[str, np.ndarray], every: int) -> str:
    head = " | ".join(COLUMNS)
    lines = [head, " | ".join("---" for _ in COLUMNS)]
    for i in range(0, len(rows["t_s"]), every):
        lines.append(" | ".join(f"{rows[c][i]:.2f}" if c == "t_s" else f"{rows[c][i]:+.3f}"
                                for c in COLUMNS))  # fmt: skip
    return "\n".join(lines)


def plot(rows: dict[str, np.ndarray], title: str, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = rows["t_s"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    panels = (
        ("pelvis_x", "pelvis x [m]"),
        ("pelvis_y", "pelvis y [m] (weight shift)"),
        ("pelvis_z", "pelvis height [m]"),
    )
    for ax, (key, label) in zip(axes[:3], panels, strict=True):
        ax.plot(t, rows[key], "C0", label="robot")
        ax.plot(t, rows[f"{key}_ref"], "C0--", label="reference")
        ax.set_ylabel(label)
        ax.legend(loc="best")
    for side, color in (("lfoot", "C1"), ("rfoot", "C2")):
        axes[3].plot(t, rows[f"{side}_z"], color, label=f"{side} robot")
        axes[3].plot(t, rows[f"{side}_z_ref"], f"{color}--", label=f"{side} reference")
    axes[3].set_ylabel("foot height [m]")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(loc="best", ncol=2)
    axes[0].set_title(title)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def trace(
    teacher: str,
    data: str,
    clip: str,
    split: str = "test",
    zero: bool = False,
    latency_ms: tuple[float, float] | None = None,
) -> dict[str, np.ndarray]:
    """Track ``clip`` of ``data``'s ``split`` with ``teacher`` (``zero``: in the teacher's
    environment, a zero residual, so the targets are the reference's own joints: what the PD
    alone makes of the clip; ``latency_ms``: instead of rgd sim's); its per-frame columns."""
    from train.envs.motion_lib import MotionLibrary
    from train.eval_tracking.teacher import env_for
    from train.teacher.checkpoint import load_teacher
    from train.teacher.evaluate import record_clips, teacher_act

    policy, env = load_teacher(teacher)
    cfg = env_for(env, "sim")
    if zero and not cfg.residual:
        raise SystemExit(f"{teacher}: not a residual teacher; --zero-residual needs one")
    act = (lambda e: e.teacher_targets(np.zeros((e.n, 23)))) if zero else teacher_act(policy)
    lib = MotionLibrary.from_dir(data, split)
    if clip not in lib.names:
        raise SystemExit(f"{data} ({split}): no clip {clip!r}; clips: {', '.join(lib.names)}")
    c = lib.names.index(clip)
    rec = record_clips(act, lib, cfg, [c], latency_ms=latency_ms)[c]
    return trace_rows(rec, float(lib.fps))


def _latency_arg(text: str) -> tuple[float, float]:
    try:
        return check_latency_ms(parse_latency_ms(text))
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--teacher", required=True, help="Teacher run, teacher.pt or checkpoint.")
    ap.add_argument("--data", required=True, help="Data folder (rgd data build's OUT).")
    ap.add_argument("--clip", required=True, help="Clip name, e.g. walk_forward_00000.")
    ap.add_argument("--split", default="test", help="Split list the clip is in.")
    ap.add_argument(
        "--zero-residual",
        action="store_true",
        help="Zero residual instead of the policy: the reference's joints as targets.",
    )
    ap.add_argument(
        "--latency",
        type=_latency_arg,
        help="Command latency [ms], MS or MIN:MAX (default: rgd sim's, 18:30).",
    )
    ap.add_argument("--every", type=int, default=10, help="Print every N-th frame.")
    ap.add_argument("--plot", help="Write the pelvis and feet against the reference (PNG).")
    ap.add_argument("--json", help="Write the per-frame columns and the foot lifts (JSON).")
    a = ap.parse_args(argv)
    rows = trace(a.teacher, a.data, a.clip, a.split, a.zero_residual, a.latency)
    print(table(rows, max(1, a.every)))
    lift = foot_lift(rows)
    print(" ".join(f"{k} {v:.3f}" for k, v in lift.items()))
    steps = step_times(rows)
    print(" ".join(f"{k} {v}" for k, v in steps.items()))
    if a.plot:
        who = "zero residual: the reference's joints as targets" if a.zero_residual else a.teacher
        if a.latency is not None:
            who += f", latency {format_latency_ms(a.latency)} ms"
        print(f"plot: {plot(rows, f'{a.clip} ({who})', a.plot)}")
    if a.json:
        from train.teacher.evaluate import eval_latency

        blob = {"teacher": a.teacher, "clip": a.clip, "split": a.split,
                "latency_ms": list(eval_latency(a.latency)), **lift, **steps,
                "frames": {k: v.tolist() for k, v in rows.items()}}  # fmt: skip
        Path(a.json).write_text(json.dumps(blob))
        print(f"json: {a.json}")


if __name__ == "__main__":
    main()
