"""Students: diffusion denoiser, baselines, the fast TorchScript form, and a tiny overfit."""

from __future__ import annotations

import io

import pytest
import torch

from policies.config import StudentConfig
from policies.layers import randomize_zero_init_
from policies.student import DiffusionStudent, MLPStudent, build_student
from policies.student_fast import fast_student
from rgd.config import preset


def _student(kind="diffusion", name="quick", **kw):
    torch.manual_seed(0)
    base = preset("net.student", name).model_dump()
    s = build_student(StudentConfig.model_validate({**base, "kind": kind, **kw}))
    randomize_zero_init_(s, std=0.05)
    s.history_norm.set_stats(torch.randn(750) * 0.2, torch.rand(750) + 0.5)
    s.cond_norm.set_stats(torch.randn(s.cond_dim) * 0.2, torch.rand(s.cond_dim) + 0.5)
    return s.eval()


def _script_roundtrip(module):
    ts = torch.jit.script(module)
    buf = io.BytesIO()
    torch.jit.save(ts, buf)
    buf.seek(0)
    return torch.jit.load(buf)


@pytest.mark.parametrize(("kind", "cond_dim"), [("diffusion", 64), ("explicit", 69), ("mlp", 64)])
def test_shapes_and_losses(kind, cond_dim, seeded):
    s = _student(kind).train()
    assert s.cond_dim == cond_dim
    h, c, a = torch.randn(8, 750), torch.randn(8, cond_dim), torch.randn(8, 23)
    loss = s.loss(a, h, c, seeded)
    assert loss.shape == () and torch.isfinite(loss)
    loss.backward()
    assert all(p.grad is not None for p in s.parameters())
    out = s.eval().sample(h, c, torch.zeros(8, 23), 5)
    assert out.shape == (8, 23) and out.dtype == torch.float32


def test_paper_student_is_four_layers_of_256():
    s = build_student(preset("net.student", "paper"))
    assert isinstance(s, DiffusionStudent) and len(s.layers) == 4
    assert all(lin.in_features == lin.out_features == 256 for lin in s.layers)


def test_final_layer_sees_the_condition():
    """With every modulation at zero (AdaLN-Zero init), the latent still reaches the output."""
    torch.manual_seed(0)
    s = DiffusionStudent(StudentConfig(width=32, depth=2, cond_width=32, freq_dim=16)).eval()
    h, x, t = torch.randn(1, 750), torch.randn(1, 23), torch.tensor([5])
    a = s(x, t, h, torch.zeros(1, 64))
    b = s(x, t, h, torch.ones(1, 64))
    assert not torch.allclose(a, b)


def test_deeper_condition_encoder_matches_its_fast_form():
    """``cond_depth`` adds SiLU + linear layers to the condition path, in the eager student
    and in student.ts alike; depth 1 keeps the old parameter names (old checkpoints load)."""
    assert "cond_mlp.1.weight" in _student().state_dict()
    s = _student(name="default", cond_depth=3)
    assert [k for k in s.state_dict() if k.startswith("cond_mlp")] == [
        f"cond_mlp.{i}.{p}" for i in (1, 3, 5) for p in ("weight", "bias")
    ]
    ts, shallow = _script_roundtrip(fast_student(s, 2)), _student(name="default")
    g = torch.Generator().manual_seed(2)
    with torch.no_grad():
        for b in (1, 3):
            h, c = torch.randn(b, 750, generator=g), torch.randn(b, 64, generator=g)
            n = torch.zeros(b, 23)
            want = s.sample(h, c, n, 2)
            assert (ts(h, c, n) - want).abs().max() <= 1e-5
            assert (shallow.sample(h, c, n, 2) - want).abs().max() > 1e-3


@pytest.mark.parametrize("kind", ["diffusion", "explicit"])
@pytest.mark.parametrize("name", ["quick", "default"])
def test_fast_student_matches_eager_after_save_and_load(kind, name):
    """student.ts parity: eager DDIM vs the TorchScript fast form, <= 1e-5, all table steps,
    single sample (preallocated-buffer path) and batch."""
    s = _student(kind, name)
    ts = _script_roundtrip(fast_student(s, 10))
    assert ts.table_steps() == [1, 2, 5, 10]
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for b in (1, 4):
            h = torch.randn(b, 750, generator=g)
            c = torch.randn(b, s.cond_dim, generator=g)
            n = torch.randn(b, 23, generator=g)
            for k in (1, 2, 5, 10):
                want = s.sample(h, c, n, k)
                assert (ts.act_steps(h, c, n, k) - want).abs().max() <= 1e-5
            assert (ts(h, c, n) - s.sample(h, c, n, 10)).abs().max() <= 1e-5
        # repeated single-sample calls reuse the buffers without leaking state between ticks
        h2 = torch.randn(1, 750, generator=g)
        first = ts(h2, c[:1], n[:1]).clone()
        ts(torch.randn(1, 750, generator=g), c[:1], n[:1])
        assert torch.equal(ts(h2, c[:1], n[:1]), first)


def test_fast_mlp_student_matches_eager():
    s = _student("mlp")
    ts = _script_roundtrip(fast_student(s, 10))
    h, c = torch.randn(3, 750), torch.randn(3, 64)
    with torch.no_grad():
        assert (ts(h, c, torch.zeros(3, 23)) - s(h, c)).abs().max() <= 1e-5
    assert ts.ddim_steps == 1


def test_sampling_is_deterministic_and_uses_the_noise():
    s = _student()
    h, c = torch.randn(2, 750), torch.randn(2, 64)
    with torch.no_grad():
        a = s.sample(h, c, torch.zeros(2, 23), 10)
        b = s.sample(h, c, torch.zeros(2, 23), 10)
        n = s.sample(h, c, torch.randn(2, 23), 10)
    assert torch.equal(a, b) and not torch.allclose(a, n)


def test_unknown_step_count_is_refused():
    ts = torch.jit.script(fast_student(_student(), 10))
    with pytest.raises(torch.jit.Error, match="no table"):
        ts.act_steps(torch.zeros(1, 750), torch.zeros(1, 64), torch.zeros(1, 23), 3)


def _fit(student, steps: int, seed: int = 0) -> tuple[float, float]:
    """Train on a fixed action map; relative squared error of 10-step DDIM samples
    (noise 0) before and after."""
    g = torch.Generator().manual_seed(seed)
    h = torch.randn(256, 750, generator=g)
    c = torch.randn(256, student.cond_dim, generator=g)
    w_h = torch.randn(750, 23, generator=g) / 750**0.5
    w_c = torch.randn(student.cond_dim, 23, generator=g) / 8.0
    act = torch.tanh(h @ w_h + c @ w_c)

    def rel() -> float:
        student.eval()
        with torch.no_grad():
            pred = student.sample(h, c, torch.zeros(256, 23), 10)
        return float((pred - act).pow(2).mean() / act.pow(2).mean())

    before = rel()
    opt = torch.optim.Adam(student.parameters(), lr=2e-3)
    student.train()
    for _ in range(steps):
        idx = torch.randint(0, 256, (64,), generator=g)
        loss = student.loss(act[idx], h[idx], c[idx], g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return before, rel()


@pytest.mark.parametrize("cls", [DiffusionStudent, MLPStudent])
def test_student_fits_a_fixed_action_map(cls):
    """Regression on the x0 prediction is wired right: 10-step DDIM samples (noise 0)
    reproduce a fixed map from (history, latent) to actions after a short training."""
    torch.manual_seed(0)
    s = cls(StudentConfig(width=128, depth=2, cond_width=128, freq_dim=32))
    before, after = _fit(s, 200)
    assert before > 0.5 and after < 0.05, (before, after)


@pytest.mark.parametrize(("which", "want"), [("sampler", {0, 99}), ("all", set(range(100)))])
def test_loss_draws_steps_from_all_or_the_samplers(which, want):
    """Few-step training: with ``loss_timesteps=sampler`` the x0 loss only sees the steps
    2-step DDIM visits (99 and 0 of 100); by default every training step."""
    s = _student(name="default", ddim_steps=2, loss_timesteps=which)
    seen: set[int] = set()
    denoise = s.denoise

    def recording(x_t, t, c):
        seen.update(t.tolist())
        return denoise(x_t, t, c)

    s.denoise = recording
    g = torch.Generator().manual_seed(0)
    a, h, c = torch.randn(4096, 23), torch.randn(4096, 750), torch.randn(4096, 64)
    assert torch.isfinite(s.loss(a, h, c, generator=g))
    assert seen == want


@pytest.mark.parametrize("kind", ["diffusion", "mlp"])
def test_an_action_chunk_student_runs_its_first_action_the_same_eager_and_scripted(kind):
    """``action_horizon`` 3: the network predicts 69 values, the run-time form returns the
    first 23 (the contract stays one action), equal to the eager chunk's head in both the
    single-sample and the batched path, the later actions starting from zero noise."""
    s = _student(kind, "default", action_horizon=3)
    assert s.out_dim == 69
    ts = _script_roundtrip(fast_student(s, 2))
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for b in (1, 4):
            h, c = torch.randn(b, 750, generator=g), torch.randn(b, 64, generator=g)
            n = torch.randn(b, 23, generator=g) if kind == "diffusion" else torch.zeros(b, 23)
            out = ts(h, c, n)
            assert out.shape == (b, 23)
            if kind == "diffusion":
                chunk = s.sample_chunk(h, c, torch.cat([n, torch.zeros(b, 46)], 1), 2)
                assert chunk.shape == (b, 69)
            else:
                chunk = s(h, c)
            assert (out - chunk[:, :23]).abs().max() <= 1e-5
            assert (s.sample(h, c, n, 2) - out).abs().max() <= 1e-5
    loss = s.train().loss(torch.randn(4, 69), torch.randn(4, 750), torch.randn(4, 64))
    assert torch.isfinite(loss)
