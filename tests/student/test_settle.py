"""The settle phase in DAgger: episodes go on past the clip's end (``dagger.settle_s``), the
teacher labelling a hold of the last frame and the latent student conditioned on the idle
prompt's latent, looped as ``rgd serve`` loops it."""

from __future__ import annotations

import numpy as np
import pytest

from policies.export import export_random
from policies.observation import LATENT_DIM, TOKEN_HZ
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Motion
from tests.student.conftest import quick_student_config
from train.student.latents import (
    IdleLatents,
    LatentError,
    generate_idle_latents,
    load_generator_runner,
)
from train.student.runner import StudentTrainer


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    return export_random(tmp_path_factory.mktemp("shipped") / "art", seed=0, preset="quick")


def test_idle_latent_loops_as_the_daemon_loops_it():
    rng = np.random.default_rng(0)
    seqs = [rng.standard_normal((n, LATENT_DIM)).astype(np.float32) for n in (3, 5)]
    idle = IdleLatents(seqs)
    t = np.arange(0.0, 3.0, 0.02)
    for v, s in enumerate(seqs):
        daemon = Motion(prompt=None, tokens=s, done=True, loop=True)
        want = np.stack([daemon.token(x, TOKEN_HZ) for x in t])
        np.testing.assert_array_equal(idle.tokens(np.full(len(t), v), t), want)
    np.testing.assert_allclose(idle.length_s, [3 / TOKEN_HZ, 5 / TOKEN_HZ])


def test_settle_episodes_condition_on_the_idle_latent(student_data, teacher_file, shipped,
                                                      tmp_path):  # fmt: skip
    cfg = quick_student_config(student_data, teacher_file, None, tmp_path / "run", export=False,
                               generator=str(shipped), latents="generate", num_envs=2,
                               dagger={"settle_s": 0.3, "steps_per_env": 4})  # fmt: skip
    assert cfg.idle_prompt == ServeConfig().idle_prompt  # what the daemon loops after motions
    tr = StudentTrainer(cfg)
    want = generate_idle_latents(load_generator_runner(shipped), cfg.idle_prompt,
                                 cfg.idle_duration_s, cfg.idle_variants, cfg.seed)  # fmt: skip
    for a, b in zip(tr.idle.sequences, want.sequences, strict=True):
        np.testing.assert_array_equal(a, b)
    env, col = tr.env, tr.collector
    assert env.hold_frames == 15
    n = env.lib.length[env.clip]
    env.frame[:] = n - 1  # the clips' last frames, then the settle phase
    env.frame[0] = n[0] - 3
    seen_idle = 0
    for _ in range(5):
        cond, past = col.condition(), env.past_end()
        clip_tok = tr.latents.tokens(env.clip, col.variant, env.frame)
        t = (env.frame - n) / env.lib.fps + col.idle_offset_s
        idle_tok = tr.idle.tokens(col.idle_variant, t)
        for i in range(env.n):
            np.testing.assert_array_equal(cond[i], idle_tok[i] if past[i] else clip_tok[i])
        seen_idle += int(past.sum())
        env.frame += 1
    assert seen_idle == 4 + 2  # env 1 past its end from its 2nd step, env 0 from its 4th
    tr.collector.collect(4, beta=1.0)  # the hold runs through the real env
    assert tr.buffer.size == 8
    env.close()


def test_a_settle_phase_needs_the_generator_of_the_idle_latent(
    student_data, teacher_file, autoencoder_run, tmp_path
):
    cfg = quick_student_config(student_data, teacher_file, autoencoder_run, tmp_path / "r",
                               dagger={"settle_s": 1.0})  # fmt: skip
    with pytest.raises(LatentError, match="settle_s=1 needs --generator"):
        StudentTrainer(cfg)
    assert not (tmp_path / "r").exists()  # refused before anything is written
    explicit = quick_student_config(student_data, teacher_file, None, tmp_path / "x",
                                    dagger={"settle_s": 1.0}, net={"kind": "explicit"})  # fmt: skip
    assert not explicit.needs_idle_latent  # it holds its last reference target instead
