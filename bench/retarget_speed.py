"""Benchmark retargeting throughput (G1 frames at 50 Hz per second, one process).

    python bench/retarget_speed.py [--data DATA/humanml3d] [--clips 20] [--phc-clips 3]

``fast`` builds datasets (goal: the default rgd-synth preset, ~10k clips, well under an hour
on 2 cores); ``phc`` is the explicit-pipeline baseline (1000 optimization iterations per clip).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def run(clips, setting: str) -> dict:
    from sim.retarget.api import retarget

    retarget(clips[0][2][:40], 20.0, setting)  # warm-up: model build, caches
    frames = src = 0
    t0 = time.perf_counter()
    for _name, _fam, j in clips:
        m = retarget(j, 20.0, setting)
        frames += m.num_frames
        src += len(j)
    dt = time.perf_counter() - t0
    return {"setting": setting, "clips": len(clips), "g1_frames": frames, "seconds": dt,
            "g1_frames_per_s": frames / dt, "source_frames_per_s": src / dt}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="HumanML3D folder (default: a small rgd-synth library)")
    ap.add_argument("--clips", type=int, default=20, help="clips for the fast setting")
    ap.add_argument("--phc-clips", type=int, default=3, help="clips for the phc setting")
    ap.add_argument("--json", dest="json_out")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from retarget_common import load_clips  # this folder is on sys.path when run as a script

    clips = load_clips(a.data, a.clips)
    res = [run(clips, "fast"), run(clips[-a.phc_clips :], "phc")]
    motion_s = sum(len(j) - 1 for _n, _f, j in clips) / 20.0
    print(f"{len(clips)} clips, {motion_s:.0f} s of motion")
    head = ("setting", "clips", "G1 frames", "seconds", "frames/s (50 Hz)")
    print(f"{head[0]:8s} {head[1]:>5s} {head[2]:>9s} {head[3]:>8s} {head[4]:>17s}")
    for r in res:
        print(f"{r['setting']:8s} {r['clips']:5d} {r['g1_frames']:9d} {r['seconds']:8.1f} "
              f"{r['g1_frames_per_s']:17.0f}")  # fmt: skip
    hours = 10_000 * 5.0 * 50 / (2 * res[0]["g1_frames_per_s"]) / 3600
    print(f"fast: 10,000 clips of 5 s on 2 workers ~ {hours:.2f} h (goal: well under 1 h)")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
