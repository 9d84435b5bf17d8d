"""In-process evaluation runs an action-chunk student as its manifest says, or as told."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.artifact import load_artifact
from policies.config import StudentConfig
from policies.export import export_artifact, random_modules
from policies.layers import randomize_zero_init_
from policies.student import build_student
from train.envs.config import TrackingEnvConfig
from train.envs.motion_lib import MotionLibrary
from train.eval_tracking.inprocess import artifact_act
from train.student.latents import ClipLatents
from train.teacher.evaluate import record_clips


@pytest.fixture(scope="module")
def chunk_artifact(tmp_path_factory):
    torch.manual_seed(0)
    cfg = StudentConfig(width=32, depth=2, cond_width=32, freq_dim=16, ddim_steps=2,
                        action_horizon=4, ensemble_decay=0.0)  # fmt: skip
    s = build_student(cfg)
    randomize_zero_init_(s, std=0.3)  # actions that move from tick to tick
    _, gen, _ = random_modules("quick", seed=1)
    out = export_artifact(tmp_path_factory.mktemp("art") / "a", s, gen, None, name="chunk")
    return load_artifact(out, load_generator=False)


def _targets(art, ensemble, lib):
    lat = ClipLatents([[np.zeros((20, 64), np.float32)] for _ in range(lib.num_clips)], fps=50.0)
    act = artifact_act(art, lat, ensemble=ensemble)
    rec = record_clips(act, lib, TrackingEnvConfig(residual=False), list(range(lib.num_clips)))
    return np.concatenate([r["q_des"] for r in rec.values()])


def test_the_manifest_s_ensemble_is_what_runs_and_off_or_a_decay_overrides_it(
    chunk_artifact, eval_data
):
    lib = MotionLibrary.from_dir(eval_data, "test")
    manifest, mean = _targets(chunk_artifact, "manifest", lib), _targets(chunk_artifact, 0.0, lib)
    off, newest = _targets(chunk_artifact, "off", lib), _targets(chunk_artifact, 10.0, lib)
    np.testing.assert_allclose(manifest, mean, atol=1e-3)  # TorchScript's later runs: ~1e-5
    assert np.abs(off - mean).max() > 0.1
    np.testing.assert_allclose(newest, off, atol=1e-2)  # weight e^-10 on the older chunks
