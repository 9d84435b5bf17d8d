"""The student's latents: the token at an elapsed time is the daemon's token for it, and
encoded latents are the autoencoder's encoding of the clip's own features."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.observation import LATENT_DIM, TOKEN_HZ
from rgd.daemon.controller import Motion, token_index
from train.envs.motion_lib import MotionLibrary
from train.student.latents import (
    ClipLatents,
    LatentError,
    build_latents,
    clip_motions,
    feature_path,
)

FPS = 50.0


def test_same_elapsed_time_gives_the_same_token_as_the_daemon():
    rng = np.random.default_rng(0)
    seqs = [rng.standard_normal((n, LATENT_DIM)).astype(np.float32) for n in (3, 7)]
    lat = ClipLatents([[s] for s in seqs], fps=FPS)
    for c, s in enumerate(seqs):
        daemon = Motion(prompt=None, tokens=s, done=True)  # a fully generated prompt
        # every control frame of the clip and well past its end (held at the last token)
        frames = np.arange(0, int((len(s) + 2) / TOKEN_HZ * FPS))
        got = lat.tokens(np.full(len(frames), c), np.zeros(len(frames), np.int64), frames)
        want = np.stack([daemon.token(f / FPS, TOKEN_HZ) for f in frames])
        np.testing.assert_array_equal(got, want)
        assert daemon.underruns == 0
    # token boundaries: 5 tokens/s -> a new token every 10 frames at 50 Hz
    rows = lat.slots(np.zeros(4, np.int64), np.zeros(4, np.int64), np.array([0, 9, 10, 19]))
    assert rows.tolist() == [0, 0, 1, 1]
    assert [token_index(f / FPS, TOKEN_HZ) for f in (0, 9, 10, 19, 20)] == [0, 0, 1, 1, 2]


def test_encoded_latents_are_the_autoencoders(student_data, autoencoder_run):
    from train.language.models import load_autoencoder

    ae, _ = load_autoencoder(autoencoder_run)
    motions = clip_motions(student_data, "train", None)
    lib = MotionLibrary.from_dir(student_data, "train")
    assert [m.name for m in motions] == lib.names
    lat = build_latents(student_data, motions, ae, "encode")
    assert lat.num_clips == 3 and lat.sources == ("encode",)
    for c, m in enumerate(motions):
        raw = torch.from_numpy(np.load(feature_path(student_data, m)))
        n = len(raw) // ae.downsample
        with torch.no_grad():
            want = ae.encode(ae.normalize(raw[: n * ae.downsample])[None])[0].numpy()
        np.testing.assert_allclose(lat.variants[c][0], want, rtol=1e-5, atol=1e-5)
        # 20 fps features, 4x downsampling: one token per 0.2 s of the clip
        assert len(want) == pytest.approx(m.duration_s * TOKEN_HZ, abs=1)


def test_clip_without_features_is_named(student_data, autoencoder_run, tmp_path):
    from tests.envs.motions import standing, write_dataset
    from train.language.models import load_autoencoder

    root = write_dataset(tmp_path, {"train": [standing(1.0, name="lonely")]})
    ae, _ = load_autoencoder(autoencoder_run)
    with pytest.raises(LatentError, match="lonely: no HumanML3D features"):
        build_latents(root, clip_motions(root, "train", None), ae, "encode")
