"""The students' run-time forms, written for TorchScript and for a 50 Hz, one-core budget.

``FastDiffusionStudent`` computes exactly what ``DiffusionStudent.sample`` computes, but:

* the input normalizations are folded into the first layer's weights;
* everything that depends only on the DDIM step (step embedding -> modulations, the final
  layer's step term, the DDIM coefficients) is a table built at export, per step count;
* the condition part of all modulations is one matrix product per tick, added to the table
  for all steps at once, and split into per-layer vectors once (``unbind``);
* for a single sample the AdaLN shift/scale ride on ``layer_norm``'s affine arguments, and
  the gated residual is one ``addcmul``, so each backbone layer is four kernel calls.

Interface of both run-time students (what ``student.ts`` exposes):
``forward(history [B, 750], cond [B, C], noise [B, 23]) -> action [B, 23]`` with the
artifact's DDIM steps, and ``act_steps(history, cond, noise, steps)`` for the ablation.
A student with an ``action_horizon`` above 1 denoises its whole chunk (the later actions from
zero noise) and returns the first action: the contract does not change.
"""

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from policies.diffusion import ddim_timesteps, ddim_x0_coefficients
from policies.student import DiffusionStudent, MLPStudent, pad_noise

TABLE_STEPS = (1, 2, 5, 10)


def _fold_normalizer(lin: nn.Linear, mean: Tensor, std: Tensor) -> tuple[Tensor, Tensor]:
    """Weights of ``lin((x - mean) / std)`` as a plain linear map of ``x``."""
    w = lin.weight / std[None]
    return w, lin.bias - w @ mean


class FastDiffusionStudent(nn.Module):
    """Inference-only DDIM sampler of a trained ``DiffusionStudent`` (see module docstring).

    Not re-entrant: a single-sample call writes its modulations into preallocated buffers
    whose per-layer views are made once, here (one control thread per module).
    """

    w_c: list[Tensor]
    b_c: list[Tensor]
    w_layers: list[Tensor]
    b_layers: list[Tensor]
    tables: dict[int, Tensor]
    coefs: dict[int, list[list[float]]]
    buf_mod: dict[int, Tensor]
    buf_out: dict[int, Tensor]
    vecs: dict[int, list[Tensor]]
    outs: dict[int, list[Tensor]]
    c0_col: dict[int, Tensor]
    out_scaled: dict[int, Tensor]
    w_out_scaled: dict[int, list[Tensor]]

    def __init__(self, s: DiffusionStudent, ddim_steps: int, table_steps=TABLE_STEPS):
        super().__init__()
        with torch.no_grad():
            wh, bh = _fold_normalizer(s.history_embed, s.history_norm.mean, s.history_norm.std)
            wc, bc = _fold_normalizer(s.cond_embed, s.cond_norm.mean, s.cond_norm.std)
            self.w_in = nn.Parameter(torch.cat([wh, wc], 1).t().contiguous())
            self.b_in = nn.Parameter(bh + bc)
            hidden = [_transposed(lin) for lin in s.cond_mlp if isinstance(lin, nn.Linear)]
            self.w_c = [w.data for w, _ in hidden]
            self.b_c = [b.data for _, b in hidden]
            # condition part of the modulations and of the final layer: one product per tick
            w_mod = torch.cat([s.mod_c.weight, s.out_c.weight], 0)
            self.w_mod = nn.Parameter(w_mod.t().contiguous())
            self.b_mod = nn.Parameter(torch.cat([s.mod_c.bias, torch.zeros(s.out_dim)]))
            self.w_x, self.b_x = _transposed(s.x_in)
            # plain lists: TorchScript indexes them without a kernel call
            self.w_layers = [_transposed(lin)[0].data for lin in s.layers]
            self.b_layers = [_transposed(lin)[1].data for lin in s.layers]
            self.w_out = nn.Parameter(s.out.weight.t().contiguous())
        self.width, self.depth, self.n_mod = s.width, s.depth, s.n_mod
        self.history_dim, self.cond_dim, self.action_dim = s.history_dim, s.cond_dim, s.action_dim
        self.out_dim = s.out_dim
        self.x_single = torch.zeros(1, s.out_dim)  # the chunk's start: noise, then zeros
        self.ddim_steps = ddim_steps
        self.n_vec = 3 * s.depth + 2
        steps = sorted({*table_steps, ddim_steps})
        self.tables = {}
        self.coefs = {}
        # single-sample path: per step count, buffers for modulations [S, n_mod] and output
        # terms [S, A], and views of them made once (they alias the buffers, also after
        # torch.jit.save/load, so a tick writes two buffers and creates no tensors for them)
        self.buf_mod = {}
        self.buf_out = {}
        self.vecs = {}
        self.outs = {}
        # DDIM update folded into the output layer: x_next = y @ (c0 W) + c0 (o_t + o_c) + cx x
        self.c0_col = {}
        self.out_scaled = {}
        self.w_out_scaled = {}
        for k in steps:
            self.tables[k], self.coefs[k] = self._table(s, k)
            c0 = torch.tensor(self.coefs[k][1])[:, None]
            self.c0_col[k] = c0
            self.out_scaled[k] = (self.tables[k][:, self.n_mod :] * c0).contiguous()
            self.w_out_scaled[k] = [(self.w_out.data * float(v)).contiguous() for v in c0[:, 0]]
            bm, bo = torch.zeros(k, self.n_mod), torch.zeros(k, self.out_dim)
            self.buf_mod[k], self.buf_out[k] = bm, bo
            self.vecs[k] = list(bm.view(k * self.n_vec, self.width).unbind(0))
            self.outs[k] = list(bo.unbind(0))
        for p in self.parameters():
            p.requires_grad_(False)

    @staticmethod
    @torch.no_grad()
    def _table(s: DiffusionStudent, steps: int) -> tuple[Tensor, list[list[float]]]:
        """[S, n_mod + A] step terms (scale entries +1, output bias folded) and (c_x, c_0)."""
        ts = ddim_timesteps(s.train_timesteps, steps)
        st = F.silu(s.t_embed(ts.float()))
        mod = s.mod_t(st)
        w = s.width
        for i in range(s.depth + 1):  # 1 + scale, so layer_norm's weight is the scale
            o = 3 * w * i + w
            mod[:, o : o + w] += 1.0
        out = s.out_t(st) + s.out.bias
        cx, c0 = ddim_x0_coefficients(s.ac, ts)
        return torch.cat([mod, out], 1).contiguous(), [cx.tolist(), c0.tolist()]

    def _tick(self, history: Tensor, cond: Tensor) -> Tensor:
        """Per-tick condition terms [B, n_mod + A]."""
        c = torch.addmm(self.b_in, torch.cat([history, cond], 1), self.w_in)
        for i in range(len(self.w_c)):
            c = torch.addmm(self.b_c[i], F.silu(c), self.w_c[i])
        return torch.addmm(self.b_mod, F.silu(c), self.w_mod)

    def _single(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        """One sample: modulations land in the preallocated buffer behind ``vecs``/``outs``."""
        w = self.width
        tick, table = self._tick(history, cond), self.tables[steps]
        n = self.n_mod
        torch.add(table[:, :n], tick[:, :n], out=self.buf_mod[steps])
        torch.addcmul(
            self.out_scaled[steps], self.c0_col[steps], tick[:, n:], out=self.buf_out[steps]
        )
        vecs, outs, w_outs = self.vecs[steps], self.outs[steps], self.w_out_scaled[steps]
        cx = self.coefs[steps][0]
        x = noise
        if self.out_dim != self.action_dim:
            self.x_single[:, : self.action_dim].copy_(noise)
            x = self.x_single
        j = 0
        for k in range(steps):
            h = torch.addmm(self.b_x, x, self.w_x)
            for i in range(self.depth):
                y = F.layer_norm(h, (w,), vecs[j + 1], vecs[j], 1e-6)
                u = torch.addmm(self.b_layers[i], y, self.w_layers[i])
                h = torch.addcmul(h, vecs[j + 2], F.silu(u, inplace=True))
                j += 3
            y = F.layer_norm(h, (w,), vecs[j + 1], vecs[j], 1e-6)
            j += 2
            x = torch.addmm(torch.add(outs[k], x, alpha=cx[k]), y, w_outs[k])
        return x

    def _batch(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        w, n_mod = self.width, self.n_mod
        b = history.shape[0]
        allm = self._tick(history, cond).unsqueeze(0) + self.tables[steps].unsqueeze(1)
        mods = allm[:, :, :n_mod].reshape(steps, b, self.n_vec, w)
        cx, c0 = self.coefs[steps][0], self.coefs[steps][1]
        x = pad_noise(noise, self.out_dim)
        for k in range(steps):
            m = mods[k]
            h = torch.matmul(x, self.w_x) + self.b_x
            j = 0
            for i in range(self.depth):
                y = torch.addcmul(m[:, j], F.layer_norm(h, (w,), None, None, 1e-6), m[:, j + 1])
                u = torch.matmul(y, self.w_layers[i]) + self.b_layers[i]
                h = torch.addcmul(h, m[:, j + 2], F.silu(u))
                j += 3
            y = torch.addcmul(m[:, j], F.layer_norm(h, (w,), None, None, 1e-6), m[:, j + 1])
            x0 = torch.matmul(y, self.w_out) + allm[k, :, n_mod:]
            x = x0 if k == steps - 1 else torch.add(x0 * c0[k], x, alpha=cx[k])
        return x

    def _chunk(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        if steps not in self.tables:
            raise RuntimeError("DDIM step count has no table in this artifact")
        if history.shape[0] == 1:
            return self._single(history, cond, noise, steps)
        return self._batch(history, cond, noise, steps)

    def _run(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        x = self._chunk(history, cond, noise, steps)
        return x if self.out_dim == self.action_dim else x[:, : self.action_dim]

    def forward(self, history: Tensor, latent: Tensor, noise: Tensor) -> Tensor:
        return self._run(history, latent, noise, self.ddim_steps)

    @torch.jit.export
    def act_steps(self, history: Tensor, latent: Tensor, noise: Tensor, steps: int) -> Tensor:
        return self._run(history, latent, noise, steps)

    @torch.jit.export
    def act_chunk(self, history: Tensor, latent: Tensor, noise: Tensor, steps: int) -> Tensor:
        """The whole chunk [B, H * A] (temporal ensembling: ``policies.ensemble``)."""
        return self._chunk(history, latent, noise, steps)

    @torch.jit.export
    def table_steps(self) -> list[int]:
        return sorted(self.tables.keys())


class FastMLPStudent(nn.Module):
    """Run-time form of ``MLPStudent`` (normalization folded in; noise and steps ignored)."""

    def __init__(self, s: MLPStudent):
        super().__init__()
        with torch.no_grad():
            first: nn.Linear = s.net[0]
            mean = torch.cat([s.history_norm.mean, s.cond_norm.mean])
            std = torch.cat([s.history_norm.std, s.cond_norm.std])
            w, b = _fold_normalizer(first, mean, std)
            layers = [_copy_linear(m) if isinstance(m, nn.Linear) else m for m in s.net]
            layers[0].weight.copy_(w)
            layers[0].bias.copy_(b)
        self.net = nn.Sequential(*layers)
        self.history_dim, self.cond_dim, self.action_dim = s.history_dim, s.cond_dim, s.action_dim
        self.ddim_steps = 1

    def forward(self, history: Tensor, latent: Tensor, noise: Tensor) -> Tensor:
        return self.net(torch.cat([history, latent], 1))[:, : self.action_dim]

    @torch.jit.export
    def act_steps(self, history: Tensor, latent: Tensor, noise: Tensor, steps: int) -> Tensor:
        return self.forward(history, latent, noise)

    @torch.jit.export
    def act_chunk(self, history: Tensor, latent: Tensor, noise: Tensor, steps: int) -> Tensor:
        return self.net(torch.cat([history, latent], 1))

    @torch.jit.export
    def table_steps(self) -> list[int]:
        return [1]


def _transposed(lin: nn.Linear) -> tuple[nn.Parameter, nn.Parameter]:
    """(weight^T contiguous, bias): ``x @ w`` is the fastest one-row product here."""
    return (
        nn.Parameter(lin.weight.detach().t().contiguous()),
        nn.Parameter(lin.bias.detach().clone()),
    )


def _copy_linear(lin: nn.Linear) -> nn.Linear:
    new = nn.Linear(lin.in_features, lin.out_features, bias=lin.bias is not None)
    new.load_state_dict(lin.state_dict())
    return new


def fast_student(student: nn.Module, ddim_steps: int) -> nn.Module:
    """The run-time form of a trained student (eager; script it with ``torch.jit.script``)."""
    if isinstance(student, DiffusionStudent):
        return FastDiffusionStudent(student, ddim_steps).eval()
    if isinstance(student, MLPStudent):
        return FastMLPStudent(student).eval()
    raise TypeError(f"no run-time form for {type(student).__name__}")
