"""PPO with the quick preset learns: on a small standing task (a 10 s standing reference with
the policy gains, latency and randomization of training; untrained, the G1 falls after
~1.3 s), seeded, the robot stays up longer and earns more return within 60 iterations."""

from __future__ import annotations

import numpy as np
import pytest

from tests.envs.motions import standing, write_dataset
from tests.teacher.conftest import quick_config
from train.teacher.dist import Dist
from train.teacher.runner import TeacherTrainer


@pytest.mark.slow
def test_quick_preset_improves_return_on_standing(tmp_path):
    root = write_dataset(tmp_path / "d", {"train": [standing(10.0)]})
    base = quick_config(root, tmp_path / "run", eval_every=0, stage1_iters=60, stage2_iters=0)
    env = base.env.model_copy(update={"num_envs": 16})
    cfg = base.model_copy(
        update={"env": env, "ppo": base.ppo.model_copy(update={"steps_per_env": 24})}
    )
    tr = TeacherTrainer(cfg, Dist())
    rows = [tr.iterate() for _ in range(60)]
    tr.close()
    ret = np.array([r.get("episode/return", np.nan) for r in rows])
    length = np.array([r.get("episode/length_s", np.nan) for r in rows])
    first, last = slice(0, 15), slice(45, 60)
    assert np.nanmean(length[last]) > np.nanmean(length[first]) + 0.05
    assert np.nanmean(ret[last]) > np.nanmean(ret[first]) + 1.0
