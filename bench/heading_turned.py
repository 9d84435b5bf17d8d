"""How far the robot turns against how far its reference turns, clip by clip, in-process.

    python bench/heading_turned.py --artifacts DIR [DIR ...] --data runs/data-quick \\
        [--split all] [--families spin] [--json out.json]

The tracking success of DESIGN.md fails a clip when the key bodies' mean deviation exceeds
0.5 m (or the pitch its limit). A robot that stands still while its reference spins in place
keeps its key bodies within that, so "success" on a spin can mean "did not spin". This prints,
for each clip tracked as ``rgd eval tracking`` does in-process (latents generated from the
caption, the sim's command latency), the success and the net heading change of the robot
and of the reference over the clip [deg].
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from policies.artifact import load_artifact
from sim.geometry import rpy
from train.data.heldout import parse_families
from train.eval_tracking.config import EvalTrackingConfig
from train.eval_tracking.inprocess import run_inprocess
from train.metrics.tracking import record_metrics
from train.student.latents import tracked_clips


def turned_deg(quats: np.ndarray) -> float:
    """Net heading change over a clip [deg], yaw unwrapped frame to frame."""
    yaw = np.unwrap([rpy(q)[2] for q in quats])
    return float(np.degrees(yaw[-1] - yaw[0]))


def clips_turned(path: str, data: str, split: str, families: tuple[str, ...], seed: int):
    art = load_artifact(path)
    cfg = EvalTrackingConfig(artifacts=path, data=data, split=split, families=families,
                             clips=None, seed=seed)  # fmt: skip
    lib, motions = tracked_clips(data, split, None, families)
    records = run_inprocess(art, lib, motions, cfg, data)
    rows = []
    for c in range(lib.num_clips):
        r = records[c]
        rows.append({"clip": lib.names[c], "success": record_metrics(lib.names[c], r).success,
                     "robot_deg": round(turned_deg(r["quat"])),
                     "reference_deg": round(turned_deg(r["quat_ref"]))})  # fmt: skip
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--artifacts", nargs="+", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="all")
    ap.add_argument("--families", default="spin", help="Comma-separated families.")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    a = ap.parse_args()
    torch.set_num_threads(1)
    out = {}
    for path in a.artifacts:
        rows = clips_turned(path, a.data, a.split, parse_families(a.families), a.seed)
        out[path] = rows
        print(f"{path}:")
        for r in rows:
            ok = "success" if r["success"] else "failed "
            print(
                f"  {r['clip']:<20} {ok}  robot {r['robot_deg']:>5} deg  "
                f"reference {r['reference_deg']:>5} deg"
            )
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"data": a.data, "split": a.split, "families": a.families,
                       "seed": a.seed, "artifacts": out}, f, indent=1)  # fmt: skip
        print(f"written: {a.json}")


if __name__ == "__main__":
    main()
