"""Benchmark the rgd-synth build: time, clip count and the library's physical plausibility.

    nice python bench/synth_build.py [--preset quick|default] [--out DIR] [--json out.json]

Goals (issue 5): >= 10 000 clips in the default preset, the quick preset in well under a
minute on 2 cores; foot sliding of planted feet (cm per contact frame) ~0; no joint under
the floor. Re-running on the same folder resumes (and measures only what was left).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from rgd.config import preset
from train.data.synth import build_library


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick", choices=["quick", "default"])
    ap.add_argument("--out", default=None, help="library folder (default: a temp folder)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", dest="json_out")
    a = ap.parse_args()
    out = a.out or tempfile.mkdtemp(prefix=f"rgd-synth-{a.preset}-")
    cfg = preset("synth", a.preset, workers=a.workers)
    last = [0.0]

    def progress(done: int, total: int, name: str) -> None:
        if time.monotonic() - last[0] > 10 or done == total:
            last[0] = time.monotonic()
            print(f"  {done}/{total} {name}", flush=True)

    rep = build_library(out, cfg, progress)
    res = {
        "preset": a.preset,
        "out": out,
        "workers": a.workers,
        "clips": rep.clips,
        "written": rep.written,
        "seconds": round(rep.seconds, 1),
        "clips_per_s": round(rep.written / max(rep.seconds, 1e-9), 1),
        "hours_of_motion": round(rep.frames / 20 / 3600, 2),
        "splits": rep.splits,
        "families": len(rep.families),
        "slide_cm_per_contact_frame": rep.slide_cm,
        "slide_max_cm": rep.slide_max_cm,
        "min_joint_height_m": rep.min_height_m,
        "max_bone_err_m": rep.max_bone_err_m,
        "max_knee_deg": rep.max_knee_deg,
        "rejected": len(rep.rejected),
    }
    print(json.dumps(res, indent=2))
    if a.json_out:
        with open(a.json_out, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
