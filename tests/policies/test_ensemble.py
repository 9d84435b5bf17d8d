"""Temporal ensembling of action chunks: the weighted mean of every chunk's prediction for
this tick, per env, forgetting an env's chunks at its reset; and the artifact's runner and
the daemon's student run it as the manifest says."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.artifact import load_artifact
from policies.config import StudentConfig
from policies.ensemble import TemporalEnsemble
from policies.export import export_artifact, random_modules
from policies.layers import randomize_zero_init_
from policies.student import build_student


def test_each_tick_averages_every_chunks_prediction_for_it_by_age():
    h, a, d = 3, 2, 0.5
    w = np.exp(-d * np.arange(h))  # newest first
    chunks = [np.random.default_rng(t).normal(size=(2, h * a)) for t in range(4)]
    ens, out = TemporalEnsemble(2, h, a, d), []
    for t, c in enumerate(chunks):
        out.append(ens(c))
        if t == 1:
            ens.reset(np.array([1]))  # env 1 starts again after tick 1
    at = lambda t, k: chunks[t].reshape(2, h, a)[:, k]  # noqa: E731  chunk t's action k
    np.testing.assert_allclose(out[0], at(0, 0))  # nothing older yet
    np.testing.assert_allclose(out[1], (w[0] * at(1, 0) + w[1] * at(0, 1)) / w[:2].sum())
    want2 = (w[0] * at(2, 0) + w[1] * at(1, 1) + w[2] * at(0, 2)) / w.sum()
    np.testing.assert_allclose(out[2][0], want2[0])
    np.testing.assert_allclose(out[2][1], at(2, 0)[1])  # env 1: its own new chunk alone
    want3 = (w[0] * at(3, 0) + w[1] * at(2, 1)) / w[:2].sum()
    np.testing.assert_allclose(out[3][1], want3[1])  # the chunk of tick 0 has run out anyway


def test_a_large_decay_executes_the_newest_chunk_alone():
    ens = TemporalEnsemble(1, 4, 2, 10.0)
    for t in range(5):
        c = np.full((1, 8), float(t))
        c[0, :2] = -t
        np.testing.assert_allclose(ens(c), [[-t, -t]], atol=1e-3)


def test_ensembling_needs_a_chunk():
    with pytest.raises(ValueError, match="action_horizon > 1"):
        StudentConfig(ensemble_decay=0.5)


def _chunk_student(decay):
    torch.manual_seed(0)
    cfg = StudentConfig(width=32, depth=2, cond_width=32, freq_dim=16, ddim_steps=2,
                        action_horizon=3, ensemble_decay=decay)  # fmt: skip
    s = build_student(cfg)
    randomize_zero_init_(s, std=0.05)
    return s.eval()


def test_the_artifact_runner_ensembles_as_its_manifest_says_and_reset_forgets(tmp_path):
    _, gen, _ = random_modules("quick", seed=1)
    s = _chunk_student(0.3)
    art = load_artifact(export_artifact(tmp_path / "a", s, gen, None, name="chunk"),
                        load_generator=False)  # fmt: skip
    assert art.manifest.student.config["action_horizon"] == 3
    g = np.random.default_rng(0)
    inputs = [(g.normal(size=750).astype(np.float32), g.normal(size=64).astype(np.float32))
              for _ in range(4)]  # fmt: skip
    art.student.reset()
    got = [art.student.act(hh, z) for hh, z in inputs]
    ens = TemporalEnsemble(1, 3, 23, 0.3)
    with torch.no_grad():
        chunks = [s.sample_chunk(torch.from_numpy(hh)[None], torch.from_numpy(z)[None],
                                 torch.zeros(1, 23), 2).numpy() for hh, z in inputs]  # fmt: skip
    want = [ens(c)[0] for c in chunks]
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-5)
    assert np.abs(got[2] - chunks[2][0, :23]).max() > 1e-4  # the older chunks count
    art.student.reset()
    np.testing.assert_allclose(art.student.act(*inputs[2]), chunks[2][0, :23], atol=1e-5)


def test_without_a_decay_the_runner_executes_each_chunks_first_action(tmp_path):
    _, gen, _ = random_modules("quick", seed=1)
    s = _chunk_student(None)
    art = load_artifact(export_artifact(tmp_path / "b", s, gen, None, name="chunk"),
                        load_generator=False)  # fmt: skip
    assert art.student.ensemble is None
    h, z = np.ones(750, np.float32), np.zeros(64, np.float32)
    with torch.no_grad():
        want = s.sample(torch.from_numpy(h)[None], torch.from_numpy(z)[None], torch.zeros(1, 23), 2)
    for _ in range(2):
        np.testing.assert_allclose(art.student.act(h, z), want[0].numpy(), atol=1e-5)
