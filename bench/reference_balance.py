"""Are the reference motions ones the G1 can balance? The kinematic ZMP against the soles.

    python bench/reference_balance.py --data runs/data-quick [--split test] \\
        [--tracking docs/results/teacher_T6b_retrain_test.json] [--json out.json]

For every clip of the split: the zero-moment point of the reference's own motion
(``train.retarget.stability``, ``point=zmp``: the CoM from the G1 model, its acceleration
included) and its ground distance to the support polygon of the soles on the floor. A
reference whose ZMP leaves the soles asks for a ground force the floor cannot give: a policy
that tracks it falls, or has to leave it. Printed per family: the share of supported frames
whose ZMP is more than ``--margin`` outside the soles, and the share of frames in flight.
With ``--tracking`` (an ``rgd eval teacher`` / ``rgd eval tracking`` JSON), the clips'
outcomes are printed beside it, and the mean share of clips tracked and not.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim.g1_motion import G1Motion
from train.envs.motion_lib import motion_family, motion_paths
from train.retarget.config import StabilityConfig
from train.retarget.stability import support_distance


def clip_balance(m: G1Motion, margin: float) -> dict:
    d, _ = support_distance(m, StabilityConfig(point="zmp"))
    on = np.isfinite(d)
    return {
        "zmp_out_share": float(np.mean(d[on] > margin)) if on.any() else 0.0,
        "zmp_out_median_m": float(np.median(d[on])) if on.any() else 0.0,
        "flight_share": float(np.mean(~on)),
    }


def outcomes(path: str | None) -> dict[str, bool]:
    if not path:
        return {}
    r = json.loads(Path(path).read_text())
    rows = r.get("per_clip") or r.get("clips") or []
    return {c["name"]: bool(c["success"]) for c in rows if isinstance(c, dict)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--margin", type=float, default=0.05, help="[m] outside the soles")
    ap.add_argument("--tracking", default=None, help="eval JSON with per-clip success")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    tracked = outcomes(a.tracking)
    clips = {}
    for p in motion_paths(a.data, a.split):
        m = G1Motion.load(p)
        clips[m.name] = {"family": motion_family(m), **clip_balance(m, a.margin)}
        if m.name in tracked:
            clips[m.name]["success"] = tracked[m.name]
    fams: dict[str, list[dict]] = {}
    for c in clips.values():
        fams.setdefault(c["family"], []).append(c)
    print(f"| family | clips | ZMP > {a.margin:g} m outside the soles | in flight | tracked |")
    print("|---|---|---|---|---|")
    for f, cs in sorted(fams.items(), key=lambda kv: -np.mean([c["zmp_out_share"] for c in kv[1]])):
        out = np.mean([c["zmp_out_share"] for c in cs])
        fl = np.mean([c["flight_share"] for c in cs])
        ok = [c["success"] for c in cs if "success" in c]
        won = f"{sum(ok)}/{len(ok)}" if ok else "-"
        print(f"| {f} | {len(cs)} | {out:.2f} | {fl:.2f} | {won} |")
    summary = {}
    for k in (True, False):
        s = [c["zmp_out_share"] for c in clips.values() if c.get("success") is k]
        if s:
            key = "tracked" if k else "failed"
            summary[key] = {"clips": len(s), "zmp_out_share": float(np.mean(s))}
    if summary:
        print("mean share of frames with the ZMP off the soles:", json.dumps(summary))
    if a.json:
        out = {"data": a.data, "split": a.split, "margin_m": a.margin, "clips": clips,
               "summary": summary}  # fmt: skip
        Path(a.json).write_text(json.dumps(out, indent=1))
        print(f"written: {a.json}")


if __name__ == "__main__":
    main()
