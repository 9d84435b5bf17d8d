"""Benchmark retargeting quality: key-body error after scaling (mean and worst, m) and foot
sliding (cm per contact frame, 50 Hz) of the human clips and of their G1 retargetings.

    python bench/retarget_quality.py [--data DATA/humanml3d] [--clips 40] [--phc-clips 5]

Key-body error: distance of each of the 12 G1 key bodies to its target, the human key point
scaled to G1 proportions (what retargeting aims at). Foot sliding: mean horizontal travel of a
planted foot (ankle) between consecutive contact frames; for the human clip the same measure
on its ankles with the contact labels the retargeting detects.
"""

from __future__ import annotations

import argparse
import json
import os
from collections import defaultdict

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def human_slide_cm(joints: np.ndarray) -> float:
    """cm per contact frame of the human ankles (robot frame, 50 Hz), as for the G1."""
    from sim.g1_motion import G1_MOTION_FPS
    from sim.retarget import human as hu
    from sim.retarget.config import RetargetConfig

    c = RetargetConfig()
    j = hu.resample(hu.to_robot_frame(joints), 20.0, G1_MOTION_FPS)
    contact = hu.foot_contacts(j, G1_MOTION_FPS, c.contact_speed, c.contact_height,
                               c.min_contact_frames)  # fmt: skip
    d = n = 0.0
    for k, a in enumerate(hu.ANKLES):
        both = contact[1:, k] & contact[:-1, k]
        step = np.linalg.norm(np.diff(j[:, a, :2], axis=0), axis=-1)
        d, n = d + step[both].sum(), n + both.sum()
    return 100.0 * d / max(n, 1)


def evaluate(clips, setting: str) -> dict:
    from sim.retarget.api import keybody_error, retarget
    from train.retarget.metrics import foot_sliding

    errs, worst, slide, fam = [], [], [], defaultdict(list)
    for _name, family, j in clips:
        m, tg = retarget(j, 20.0, setting, return_targets=True)
        e = keybody_error(m, tg)
        errs.append(e.mean())
        worst.append(e.max())
        slide.append(foot_sliding(m))
        fam[family].append(e.mean())
    return {
        "setting": setting, "clips": len(clips),
        "keybody_err_mean_m": float(np.mean(errs)), "keybody_err_worst_m": float(np.max(worst)),
        "keybody_err_p95_of_clip_worst_m": float(np.percentile(worst, 95)),
        "foot_sliding_cm_per_contact_frame": float(np.mean(slide)),
        "foot_sliding_worst_clip_cm": float(np.max(slide)),
        "by_family_err_m": {k: float(np.mean(v)) for k, v in sorted(fam.items())},
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="HumanML3D folder (default: a small rgd-synth library)")
    ap.add_argument("--clips", type=int, default=40)
    ap.add_argument("--phc-clips", type=int, default=5)
    ap.add_argument("--json", dest="json_out")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from retarget_common import load_clips  # this folder is on sys.path when run as a script

    clips = load_clips(a.data, a.clips)
    human = [human_slide_cm(j) for _n, _f, j in clips]
    sub = clips[-a.phc_clips :]
    res = [evaluate(clips, "fast"), evaluate(sub, "fast"), evaluate(sub, "phc")]
    print(f"human clips: foot sliding {np.mean(human):.3f} cm per contact frame "
          f"(worst clip {np.max(human):.3f})")  # fmt: skip
    for r in res:
        print(f"{r['setting']:4s} ({r['clips']} clips): key-body error mean "
              f"{r['keybody_err_mean_m']:.4f} m, worst {r['keybody_err_worst_m']:.3f} m "
              f"(p95 of per-clip worst {r['keybody_err_p95_of_clip_worst_m']:.3f} m); foot "
              f"sliding {r['foot_sliding_cm_per_contact_frame']:.3f} cm per contact frame "
              f"(worst clip {r['foot_sliding_worst_clip_cm']:.3f})")  # fmt: skip
    fam = res[0]["by_family_err_m"]
    top = sorted(fam.items(), key=lambda kv: -kv[1])[:5]
    print("fast, hardest families (mean key-body error, m): "
          + ", ".join(f"{k} {v:.3f}" for k, v in top))  # fmt: skip
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump({"human_slide_cm": float(np.mean(human)), "results": res}, f, indent=2)


if __name__ == "__main__":
    main()
