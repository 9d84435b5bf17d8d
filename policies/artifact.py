"""Load a deployable artifact: check its manifest and files, then wrap its TorchScript files.

This is what the daemon imports. It needs torch, numpy and pydantic, plus transformers and
tokenizers for the text encoder, and never imports training code.

    art = load_artifact("artifacts/random")        # raises ArtifactError naming the field
    action = art.student.act(history, latent)      # (750,), (64,) -> (23,) float32
    for chunk in art.generator.stream("wave", 4.0, seed=0):   # (k, 64) tokens, in order
        ...

Threads: the student is meant for one thread (``torch.set_num_threads(1)`` in the control
process); ``StudentRunner`` is not re-entrant. The generator runs best on 2 cores.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from policies.ensemble import chunk_settings, ensembled_act, make_ensemble
from policies.manifest import (
    DECODER_FILE,
    GENERATOR_FILE,
    STUDENT_FILE,
    ArtifactError,
    Manifest,
    check_files,
    check_manifest,
    read_manifest,
)
from policies.masking import temporal_chunks
from policies.observation import TOKEN_HZ
from policies.text_encoder import FrozenTextEncoder, TextEncoderUnavailable, encoder_info
from sim.g1_facts import G1, G1Facts

__all__ = [
    "Artifact",
    "ArtifactError",
    "DecoderRunner",
    "GeneratorRunner",
    "StudentRunner",
    "load_artifact",
]


def _load_ts(path: Path) -> torch.jit.ScriptModule:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        try:
            m = torch.jit.load(str(path), map_location="cpu")
        except RuntimeError as e:
            raise ArtifactError(f"{path.name}: not a loadable TorchScript file ({e})") from None
    return m.eval()


def _check_attr(module: torch.jit.ScriptModule, fname: str, attr: str, want: int) -> None:
    got = getattr(module, attr, None)
    if got != want:
        raise ArtifactError(f"{fname}: {attr} {got} differs from the manifest's {want}")


class StudentRunner:
    """The student at control rate: copies inputs into preallocated tensors, no allocation
    beyond the module's own, deterministic when ``noise`` is None (zeros: DDIM eta = 0).

    A student whose manifest asks for temporal ensembling (``ensemble_decay``) executes the
    weighted mean of its last chunks' predictions (``policies.ensemble``); ``reset`` forgets
    them, as the daemon does whenever the student starts again from rest."""

    def __init__(self, module: torch.jit.ScriptModule, manifest: Manifest, warmup: int = 30):
        self.module = module
        horizon, decay = chunk_settings(manifest.student.config)
        self.ensemble = make_ensemble(1, horizon, manifest.action_dim, decay)
        self.ddim_steps = manifest.ddim_steps
        self.table_steps = list(manifest.student.table_steps)
        self.history_dim = manifest.history_dim
        self.cond_dim = manifest.student.condition_dim
        self.action_dim = manifest.action_dim
        self._h = torch.zeros(1, self.history_dim)
        self._c = torch.zeros(1, self.cond_dim)
        self._n = torch.zeros(1, self.action_dim)
        self._hn, self._cn, self._nn = self._h.numpy(), self._c.numpy(), self._n.numpy()
        self._noise_is_zero = True
        for steps in self.table_steps:  # the profiling executor specializes on early runs
            for _ in range(warmup if steps == self.ddim_steps else 3):
                self._run(steps)
        self.reset()

    def reset(self) -> None:
        """Forget the ensembled chunks (a no-op without ensembling)."""
        if self.ensemble is not None:
            self.ensemble.reset()

    def _load(self, history: np.ndarray, latent: np.ndarray, noise: np.ndarray | None) -> None:
        if np.shape(history) != (self.history_dim,):
            raise ValueError(f"history shape {np.shape(history)} != ({self.history_dim},)")
        if np.shape(latent) != (self.cond_dim,):
            raise ValueError(f"latent shape {np.shape(latent)} != ({self.cond_dim},)")
        np.copyto(self._hn[0], history, casting="same_kind")
        np.copyto(self._cn[0], latent, casting="same_kind")
        if noise is None:
            if not self._noise_is_zero:
                self._nn.fill(0.0)
                self._noise_is_zero = True
        else:
            if np.shape(noise) != (self.action_dim,):
                raise ValueError(f"noise shape {np.shape(noise)} != ({self.action_dim},)")
            np.copyto(self._nn[0], noise, casting="same_kind")
            self._noise_is_zero = False

    def _run(self, steps: int) -> np.ndarray:
        with torch.inference_mode():
            if self.ensemble is not None:
                a = ensembled_act(self.module, self.ensemble, self._h, self._c, self._n, steps)
                return a[0].astype(np.float32)
            if steps == self.ddim_steps:
                out = self.module(self._h, self._c, self._n)
            else:
                out = self.module.act_steps(self._h, self._c, self._n, steps)
        return out.numpy()[0].copy()

    def act(
        self, history: np.ndarray, latent: np.ndarray, noise: np.ndarray | None = None
    ) -> np.ndarray:
        """Action (23,) float32, home-relative: ``q_des = home + action_scale * action``."""
        self._load(history, latent, noise)
        return self._run(self.ddim_steps)

    def act_steps(
        self, history: np.ndarray, latent: np.ndarray, noise: np.ndarray | None, steps: int
    ) -> np.ndarray:
        """As ``act`` with another DDIM step count (one of ``table_steps``)."""
        if steps not in self.table_steps:
            raise ValueError(f"DDIM steps {steps} not in this artifact's {self.table_steps}")
        self._load(history, latent, noise)
        return self._run(steps)


class GeneratorRunner:
    """Text -> latent tokens. Token ``i`` covers motion time ``[i, i+1) / TOKEN_HZ`` s."""

    def __init__(
        self,
        module: torch.jit.ScriptModule,
        manifest: Manifest,
        text_encoder: FrozenTextEncoder | None = None,
        warmup: bool = True,
    ):
        info = manifest.text_encoder
        try:
            have = encoder_info(info.max_tokens)
        except TextEncoderUnavailable as e:
            raise ArtifactError(f"manifest.text_encoder: {e}") from None
        for field in ("package", "version", "sha256", "dim"):
            if getattr(info, field) != have[field]:
                raise ArtifactError(
                    f"manifest.text_encoder.{field}: {getattr(info, field)!r} differs from the "
                    f"installed encoder's {have[field]!r}"
                )
        self.module = module
        g = manifest.generator
        self.max_tokens, self.token_dim = g.max_tokens, g.token_dim
        self.cfg_scale, self.temperature = g.cfg_scale, g.temperature
        self.order, self.iterative_steps = g.order, g.iterative_steps
        self.first_chunk, self.chunk = g.first_chunk_tokens, g.chunk_tokens
        self.steps = g.sampling_steps
        self.encoder = text_encoder or FrozenTextEncoder(max_tokens=info.max_tokens)
        with torch.inference_mode():
            self._mods, self._coef = module.schedule(self.steps)
        if warmup:
            for _ in range(3):
                self.generate("warm up", 3.0 / TOKEN_HZ, seed=0)
            self.encoder.clear_cache()

    def num_tokens(self, text: str, duration_s: float | None) -> int:
        """Tokens for a duration (rounded, at least 1), or the predicted length."""
        if duration_s is not None:
            if not math.isfinite(duration_s) or duration_s <= 0:
                raise ValueError(f"duration {duration_s} s must be positive")
            n = round(duration_s * TOKEN_HZ)
        else:
            f = self.encoder.encode(text)
            with torch.inference_mode():
                n = int(self.module.predict_length(f.pooled[None])[0])
        return max(1, min(self.max_tokens, n))

    def _prepare(self, text: str, duration_s: float | None, seed: int):
        f = self.encoder.encode(text)
        n = self.num_tokens(text, duration_s)
        g = torch.Generator().manual_seed(int(seed) % (2**63))
        noise = torch.randn(n, self.token_dim, generator=g)
        perm = torch.randperm(n, generator=g)
        with torch.inference_mode():
            cond = self.module.encode_condition(
                f.pooled[None], f.tokens[None], f.mask[None], self.cfg_scale != 1.0
            )
        return f, n, noise * self.temperature, perm, cond

    def stream(
        self, text: str, duration_s: float | None = None, seed: int = 0
    ) -> Iterator[np.ndarray]:
        """Finalized tokens left to right, in chunks ``(k, 64)``; the first chunk is small."""
        _, n, noise, _, (c, ctx, ctx_mask) = self._prepare(text, duration_s, seed)
        tokens = torch.zeros(1, n, self.token_dim)
        known = torch.zeros(1, n, dtype=torch.bool)
        for s, e in temporal_chunks(n, self.first_chunk, self.chunk):
            with torch.inference_mode():
                out = self.module.fill(
                    tokens[:, :e],
                    known[:, :e],
                    torch.arange(s, e),
                    noise[s:e],
                    c,
                    ctx,
                    ctx_mask,
                    self.cfg_scale,
                    self._mods,
                    self._coef,
                )
                tokens[0, s:e] = out
                known[0, s:e] = True
            yield out.numpy().copy()

    def generate(
        self, text: str, duration_s: float | None = None, seed: int = 0, order: str | None = None
    ) -> np.ndarray:
        """All tokens ``(N, 64)``; temporal order equals ``stream``'s tokens exactly."""
        order = order or self.order
        if order == "temporal":
            return np.concatenate(list(self.stream(text, duration_s, seed)), axis=0)
        if order != "iterative":
            raise ValueError(f"unknown order {order!r}")
        f, n, noise, perm, _ = self._prepare(text, duration_s, seed)
        with torch.inference_mode():
            out = self.module.generate(
                f.pooled[None],
                f.tokens[None],
                f.mask[None],
                noise,
                perm,
                True,
                self.cfg_scale,
                self.steps,
                self.iterative_steps,
                self.first_chunk,
                self.chunk,
                1.0,
            )
        return out.numpy().copy()


class DecoderRunner:
    """Latent tokens (N, 64) -> raw motion features (4N, D) with the autoencoder's decoder."""

    def __init__(self, module: torch.jit.ScriptModule, manifest: Manifest):
        assert manifest.decoder is not None
        self.module = module
        self.feature_dim, self.downsample = (
            manifest.decoder.feature_dim,
            manifest.decoder.downsample,
        )

    def decode(self, latents: np.ndarray) -> np.ndarray:
        z = torch.as_tensor(np.asarray(latents, dtype=np.float32))
        if z.ndim != 2:
            raise ValueError(f"latents shape {tuple(z.shape)}: expected (N, 64)")
        with torch.inference_mode():
            return self.module(z[None])[0].numpy().copy()


@dataclass
class Artifact:
    path: Path
    manifest: Manifest
    student: StudentRunner
    generator: GeneratorRunner | None
    decoder: DecoderRunner | None


def load_artifact(
    path: str | Path,
    facts: G1Facts = G1,
    *,
    load_generator: bool = True,
    text_encoder: FrozenTextEncoder | None = None,
) -> Artifact:
    """Check and load ``path``; ``ArtifactError`` (message starts with the field) on refusal.

    ``load_generator=False`` skips the generator and the text encoder (student-only tools).
    """
    art_dir = Path(path)
    if not art_dir.is_dir():
        raise ArtifactError(f"artifact: {art_dir} is not a directory")
    manifest = read_manifest(art_dir)
    check_manifest(manifest, facts)
    check_files(manifest, art_dir)
    st = _load_ts(art_dir / STUDENT_FILE)
    for attr, want in (
        ("history_dim", manifest.history_dim),
        ("cond_dim", manifest.student.condition_dim),
        ("action_dim", manifest.action_dim),
        ("ddim_steps", manifest.ddim_steps),
    ):
        _check_attr(st, STUDENT_FILE, attr, want)
    gen = None
    if load_generator:
        gm = _load_ts(art_dir / GENERATOR_FILE)
        _check_attr(gm, GENERATOR_FILE, "token_dim", manifest.generator.token_dim)
        _check_attr(gm, GENERATOR_FILE, "max_tokens", manifest.generator.max_tokens)
        gen = GeneratorRunner(gm, manifest, text_encoder)
    dec = None
    if manifest.decoder is not None:
        dm = _load_ts(art_dir / DECODER_FILE)
        _check_attr(dm, DECODER_FILE, "feature_dim", manifest.decoder.feature_dim)
        dec = DecoderRunner(dm, manifest)
    return Artifact(art_dir, manifest, StudentRunner(st, manifest), gen, dec)
