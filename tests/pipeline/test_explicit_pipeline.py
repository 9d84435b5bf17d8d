"""The explicit pipeline (generate -> decode -> retarget -> reference targets) in the
daemon's own code: its output is the retargeter's, its reference rows are the tracking
environment's, its stage timings add up, and ``rgd serve`` refuses a mismatched artifact."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import rgd_exe

TEXT, DUR = "wave your right hand", 2.0


@pytest.fixture(scope="module")
def explicit_art(explicit_artifacts):
    import torch

    from policies.artifact import load_artifact

    torch.set_num_threads(1)
    return load_artifact(explicit_artifacts)


def test_retargeted_output_is_the_retargeters_on_the_same_decoded_motion(explicit_art):
    from policies.observation import REFERENCE_DIM, motion_reference
    from rgd.daemon.pipeline import PromptPipeline
    from sim.human_features import features_to_joints
    from sim.retarget.api import retarget

    pipe = PromptPipeline(explicit_art, "explicit", "fast")
    rows, stages = pipe.run(TEXT, DUR, seed=3)
    got = pipe.last
    # its input is the generator's output for the prompt, decoded by the artifact's decoder
    tokens = explicit_art.generator.generate(TEXT, DUR, seed=3)
    np.testing.assert_array_equal(got.tokens, tokens)
    feats = explicit_art.decoder.decode(tokens)
    np.testing.assert_array_equal(got.features, feats)
    assert feats.shape == (4 * len(tokens), 263)
    joints = features_to_joints(feats)
    np.testing.assert_array_equal(got.joints, joints)
    # the retargeter (the data build's ``retarget``), called on its own
    want = retarget(joints, fps=20.0, setting="fast")
    for k in ("joint_pos", "root_pos", "root_quat", "keybody_pos", "foot_contact"):
        np.testing.assert_allclose(getattr(got.motion, k), getattr(want, k), atol=1e-9, err_msg=k)
    ref = motion_reference(want.root_pos, want.root_quat, want.joint_pos, want.keybody_pos)
    assert rows.shape == (want.num_frames, REFERENCE_DIM) and rows.dtype == np.float32
    np.testing.assert_allclose(rows, ref, atol=1e-6)
    assert stages["decode"] > 0 and stages["retarget"] > 0 and stages["generate"] > 0


def test_reference_rows_are_the_tracking_envs(pipe_data):
    """Row f of ``motion_reference`` is what the env's explicit student sees at frame f."""
    from policies.observation import REFERENCE_DIM, motion_reference
    from sim.g1_motion import G1Motion
    from train.envs.config import TrackingEnvConfig
    from train.envs.motion_lib import MotionLibrary
    from train.envs.tracking_env import TrackingEnv
    from train.teacher.evaluate import eval_env_config

    m = G1Motion.load(pipe_data / "g1" / "squat_test.npz")
    lib = MotionLibrary.from_motions([m])
    frames = [0, 7, 31, m.num_frames - 2, m.num_frames - 1]
    env = TrackingEnv(eval_env_config(TrackingEnvConfig(), len(frames)), lib)
    try:
        env.set_fixed_starts([(0, f) for f in frames])
        env.reset()
        got = env.obs[:, -REFERENCE_DIM:]
    finally:
        env.close()
    rows = motion_reference(m.root_pos, m.root_quat, m.joint_pos, m.keybody_pos, m.fps)
    np.testing.assert_allclose(rows[frames], got, atol=1e-5)


@pytest.mark.parametrize("pipeline", ["latent", "explicit"])
def test_stage_timings_add_up_to_the_first_action(pipeline, latent_artifacts, explicit_artifacts):
    from train.compare.config import EvalPipelineConfig
    from train.compare.pipeline import STAGES, time_in_process

    art = explicit_artifacts if pipeline == "explicit" else latent_artifacts
    rows = time_in_process(art, pipeline, [(TEXT, DUR), ("walk forward", 1.5)],
                           EvalPipelineConfig())  # fmt: skip
    for r in rows:
        first, full = r["first"], r["full"]
        parts = sum(first[s] for s in STAGES) + first["student"]
        # measured around the whole path: the stages leave at most a little unaccounted
        assert 0.0 <= first["wall"] - parts <= 20.0 + 0.05 * first["wall"], first
        assert 0.0 <= full["wall"] - sum(full[s] for s in STAGES) <= 20.0 + 0.05 * full["wall"]
        assert first["text"] > 0 and first["generate"] > 0 and first["student"] > 0
        if pipeline == "latent":
            assert first["decode"] == first["retarget"] == 0.0
            assert full["generate"] >= first["generate"]
        else:
            assert first["decode"] > 0 and first["retarget"] > 0
            # one chunk, once decoded and retargeted: the first action waits for everything
            assert all(full[s] == first[s] for s in STAGES)


def _serve(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*rgd_exe(), "serve", *args], capture_output=True, text=True,
                          timeout=120)  # fmt: skip


def test_serve_refuses_a_pipeline_its_artifact_cannot_run(latent_artifacts, explicit_artifacts):
    r = _serve("--pipeline", "explicit", "--artifacts", latent_artifacts)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert "manifest.student.kind is 'diffusion'" in err and "explicit-reference" in err
    r = _serve("--artifacts", explicit_artifacts)  # the default pipeline is latent
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "manifest.student.kind is 'explicit'" in r.stderr and "--pipeline explicit" in r.stderr
    r = _serve("--pipeline", "sideways", "--artifacts", latent_artifacts)
    assert r.returncode == 2 and "pipeline" in r.stderr


BLOCK_TRAIN = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "train" or name.startswith("train."):
            raise ImportError("train is not importable in this test")
sys.meta_path.insert(0, Block())
"""


def test_the_explicit_worker_path_imports_no_training_code(explicit_artifacts):
    """What the generator worker runs for ``--pipeline explicit`` (load, generate, decode,
    retarget with both settings' modules) with ``train`` unimportable."""
    code = (
        BLOCK_TRAIN
        + f"""
import torch
torch.set_num_threads(1)
from rgd.cli import load_commands
load_commands(["serve", "--help"])
import rgd.daemon.server, rgd.daemon.generator_worker
from policies.artifact import load_artifact
from rgd.daemon.pipeline import PromptPipeline
import sim.retarget.phc
art = load_artifact({explicit_artifacts!r})
rows, st = PromptPipeline(art, "explicit", "fast").run("walk forward", 1.0, 0)
assert rows.shape[1] == 69 and st["retarget"] > 0
assert not any(m == "train" or m.startswith("train.") for m in sys.modules)
print("ok")
"""
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and "ok" in r.stdout, r.stderr[-3000:]
