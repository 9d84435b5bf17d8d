"""Can the teacher hold a clip's last frame? The labels of DAgger's settle phase
(``dagger.settle_s``) are its actions on that hold, so this counts where its episodes fail.

    python bench/teacher_hold.py --teacher runs/exp/T6b --data runs/data-quick \\
        [--clips 32] [--hold-s 2] [--no-dr]

The teacher's deterministic action tracks ``--clips`` training clips (evenly spaced) from
frame 0 in the student's environment (``train.student.runner.student_env_config``: the
student's termination, domain randomization unless ``--no-dr``), each episode going on
``--hold-s`` past the clip's end. Each clip's first episode is counted once: tracked to the
end of the hold, failed in the clip, or failed in the hold.
"""

from __future__ import annotations

import argparse

import torch

from train.envs.motion_lib import MotionLibrary
from train.envs.tracking_env import TrackingEnv
from train.student.config import DaggerConfig, StudentTrainConfig
from train.student.runner import student_env_config
from train.teacher import checkpoint as ck
from train.teacher.evaluate import teacher_act


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--teacher", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--clips", type=int, default=32)
    ap.add_argument("--hold-s", type=float, default=2.0)
    ap.add_argument("--no-dr", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(1)
    policy, teacher_env = ck.load_teacher(a.teacher)
    cfg = StudentTrainConfig(teacher=a.teacher, data=a.data, num_envs=a.clips,
                             domain_randomization=not a.no_dr,
                             dagger=DaggerConfig(settle_s=a.hold_s))  # fmt: skip
    lib = MotionLibrary.from_dir(a.data, "train", None)
    clips = list(range(0, lib.num_clips, max(1, lib.num_clips // a.clips)))[: a.clips]
    env = TrackingEnv(student_env_config(teacher_env, cfg), lib)
    env.set_fixed_starts([(c, 0) for c in clips])
    env.reset()
    act, first = teacher_act(policy), {}
    try:
        while len(first) < len(clips):
            res = env.step_targets(act(env))
            for ep in res.episodes:  # env i tracks clips[i]; the first episode of each counts
                i = clips.index(ep["clip"])
                if i not in first:
                    in_clip = ep["frame"] <= lib.length[ep["clip"]] - 1
                    first[i] = "ok" if not ep["failed"] else "clip" if in_clip else "hold"
    finally:
        env.close()
    n = {k: list(first.values()).count(k) for k in ("ok", "clip", "hold")}
    print(f"{a.teacher}: {len(clips)} training clips, hold {a.hold_s:g} s, "
          f"randomization {'off' if a.no_dr else 'on'}")  # fmt: skip
    print(f"tracked through the hold {n['ok']}, failed in the clip {n['clip']}, "
          f"failed in the hold {n['hold']}")  # fmt: skip


if __name__ == "__main__":
    main()
