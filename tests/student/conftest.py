"""Fixtures of the student tests: a tiny data folder laid out as ``rgd data build`` writes it
(G1 reference motions in ``g1/`` and HumanML3D features of the same names in ``humanml3d/``),
an autoencoder run and a teacher file, all built here (nothing from ``runs/``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from tests.envs.motions import squat, standing, wave, write_dataset

FEATURE_FPS = 20.0


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        yield


def _features(tmp, seconds: list[float]) -> list[np.ndarray]:
    """Real HumanML3D features (a tiny rgd-synth library), one per clip, cut to its length."""
    from train.data.synth import build_library
    from train.data.synth.config import SynthConfig

    root = tmp / "synth"
    build_library(root, SynthConfig(clips_per_family=1, families=("squat", "wave_right"),
                                    mirror=False, workers=1))  # fmt: skip
    clips = sorted((root / "new_joint_vecs").glob("*.npy"))
    out = []
    for k, s in enumerate(seconds):
        f = np.load(clips[k % len(clips)])
        n = round(s * FEATURE_FPS)
        out.append(np.resize(f, (n, f.shape[1])).astype(np.float32))
    return out


@pytest.fixture(scope="session")
def student_data(tmp_path_factory):
    """g1/: stand, squat, wave (train) and a held-out squat (test); humanml3d/ features."""
    root = tmp_path_factory.mktemp("studentdata")
    splits = {"train": [standing(2.0), squat(2.0), wave(2.0)],
              "test": [squat(1.5, depth=0.4, name="squat_test")]}  # fmt: skip
    write_dataset(root, splits)
    motions = [m for ms in splits.values() for m in ms]
    feats = _features(root, [m.duration_s for m in motions])
    d = root / "humanml3d" / "new_joint_vecs"
    d.mkdir(parents=True)
    for m, f in zip(motions, feats, strict=True):
        np.save(d / f"{m.name}.npy", f)
    return root


@pytest.fixture(scope="session")
def autoencoder_run(tmp_path_factory, student_data):
    """A quick-size autoencoder run (``model.pt``) with the data's feature and latent stats."""
    from policies.autoencoder import MotionAutoencoder
    from rgd.config import preset
    from train.language.models import encode_clips, latent_stats, save_model

    torch.manual_seed(0)
    cfg = preset("net.autoencoder", "quick")
    ae = MotionAutoencoder(cfg).eval()
    raw = [torch.from_numpy(np.load(p)) for p in
           sorted((student_data / "humanml3d" / "new_joint_vecs").glob("*.npy"))]  # fmt: skip
    cat = torch.cat(raw)
    ae.set_feature_stats(cat.mean(0), cat.std(0))
    ae.set_latent_stats(*latent_stats(encode_clips(ae, [ae.normalize(r) for r in raw], raw=True)))
    run = tmp_path_factory.mktemp("ae")
    save_model(run, "autoencoder", ae, cfg, step=0, complete=True)
    return run


@pytest.fixture(scope="session")
def teacher_file(tmp_path_factory):
    """A quick-size teacher in ``teacher.pt`` format (residual actions, the quick env)."""
    import train.teacher.config  # noqa: F401
    from policies.teacher import TeacherActorCritic
    from rgd.config import preset

    tcfg = preset("train.teacher", "quick")
    torch.manual_seed(0)
    policy = TeacherActorCritic(tcfg.net)
    p = tmp_path_factory.mktemp("teacher") / "teacher.pt"
    blob = {"net": tcfg.net.model_dump(mode="json"), "state_dict": policy.state_dict(),
            "iteration": 0, "env": tcfg.env.model_dump(mode="json"), "kept": []}  # fmt: skip
    torch.save(blob, p)
    return p


def quick_student_config(data, teacher, ae, out, **kw):
    import train.student.config  # noqa: F401
    from rgd.config import preset

    base = {
        "data": str(data),
        "teacher": str(teacher),
        "autoencoder": None if ae is None else str(ae),
        "out": str(out),
    }
    return preset("train.student", "quick", **{**base, **kw})
