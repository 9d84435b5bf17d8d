"""The trained models a run leaves behind (``model.pt``) and batched encode/decode helpers.

``model.pt`` is written at every checkpoint (EMA weights where the run keeps an EMA) with
``complete`` telling whether the run reached its last step; downstream stages read only it.
A generator's ``model.pt`` embeds the autoencoder it was trained on, so decoding its latents
needs nothing else.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from policies.autoencoder import MotionAutoencoder
from policies.config import AutoencoderConfig, GeneratorConfig
from policies.generator import MaskedAutoregressiveGenerator
from train.language.checkpoint import atomic_save

MODEL_FILE = "model.pt"


class ModelFileError(FileNotFoundError):
    """A run folder without a usable ``model.pt`` (or one of another kind)."""


def save_model(run_dir: Path, kind: str, model: nn.Module, net_cfg: Any, **meta: Any) -> Path:
    state = {
        "kind": kind,
        "net": net_cfg.model_dump(mode="json"),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        **meta,
    }
    return atomic_save(state, run_dir / MODEL_FILE)


def excluded_families(model_state: dict) -> list[str]:
    """The families a language model's run excluded (its saved ``train_config``)."""
    return list((model_state.get("train_config") or {}).get("exclude_families", []))


def autoencoder_excluded(gen_state: dict) -> list[str]:
    """The families a generator's autoencoder excluded: its entry's ``train_config``, or,
    for a generator saved before the entry kept it, the autoencoder run it names."""
    ae = gen_state["autoencoder"]
    if "train_config" not in ae and ae.get("path") and (Path(ae["path"]) / MODEL_FILE).is_file():
        ae = read_model(ae["path"], "autoencoder")
    return excluded_families(ae)


def read_model(run_dir: str | Path, kind: str) -> dict:
    p = Path(run_dir) / MODEL_FILE
    if not p.is_file():
        raise ModelFileError(f"{p}: missing (train the {kind} first, or check the run folder)")
    st = torch.load(p, map_location="cpu", weights_only=False)
    if st.get("kind") != kind:
        raise ModelFileError(f"{p}: holds a {st.get('kind')!r} model, expected a {kind!r}")
    return st


def build_autoencoder(st: dict) -> MotionAutoencoder:
    ae = MotionAutoencoder(AutoencoderConfig.model_validate(st["net"]))
    ae.load_state_dict(st["state_dict"])
    return ae.eval()


def load_autoencoder(run_dir: str | Path) -> tuple[MotionAutoencoder, dict]:
    st = read_model(run_dir, "autoencoder")
    return build_autoencoder(st), st


def load_generator(
    run_dir: str | Path,
) -> tuple[MaskedAutoregressiveGenerator, MotionAutoencoder, dict]:
    """The generator of a run and the autoencoder it was trained on."""
    st = read_model(run_dir, "generator")
    gen = MaskedAutoregressiveGenerator(GeneratorConfig.model_validate(st["net"]))
    gen.load_state_dict(st["state_dict"])
    return gen.eval(), build_autoencoder(st["autoencoder"]), st


# ---- batched encode / decode ----------------------------------------------------------------


def _batches(lengths: list[int], batch: int) -> list[list[int]]:
    order = sorted(range(len(lengths)), key=lambda i: lengths[i])
    return [order[s : s + batch] for s in range(0, len(order), batch)]


@torch.no_grad()
def encode_clips(
    ae: MotionAutoencoder,
    feats: list[Tensor],
    offset: int = 0,
    raw: bool = False,
    batch: int = 64,
    max_frames: int | None = None,
) -> list[Tensor]:
    """Latents [n_i, 64] of normalized clips [T_i, D] from frame ``offset`` on (each trimmed
    to a multiple of the downsampling, at most ``max_frames``); normalized latents unless
    ``raw``. Clips are padded at the end: the encoder is causal, so padding changes nothing
    before it."""
    ds = ae.downsample
    dev = next(ae.parameters()).device
    clips = [f[offset:] for f in feats]
    if max_frames is not None:
        clips = [c[:max_frames] for c in clips]
    lens = [(len(c) // ds) * ds for c in clips]
    out: list[Tensor | None] = [None] * len(clips)
    for idx in _batches(lens, batch):
        t = max(max(lens[i] for i in idx), ds)
        x = torch.zeros(len(idx), t, ae.feature_dim, device=dev)
        for r, i in enumerate(idx):
            x[r, : lens[i]] = clips[i][: lens[i]].to(dev)
        mu, _ = ae.encode_stats(x)
        z = mu if raw else (mu - ae.latent_mean) / ae.latent_std
        for r, i in enumerate(idx):
            out[i] = z[r, : lens[i] // ds].cpu()
    return [o if o is not None else torch.zeros(0, ae.latent_dim) for o in out]


@torch.no_grad()
def decode_latents(ae: MotionAutoencoder, latents: Tensor, lengths: Tensor) -> list[Tensor]:
    """Raw features [4 n_i, D] of normalized latents [B, N, 64] with ``lengths`` tokens
    (causal decoder: the padding after a sequence does not change it)."""
    dev = next(ae.parameters()).device
    x = ae.denormalize(ae.decode(latents.to(dev)))
    ds = ae.downsample
    return [x[i, : int(n) * ds].cpu() for i, n in enumerate(lengths)]


def latent_stats(latents: list[Tensor]) -> tuple[Tensor, Tensor]:
    z = torch.cat([z for z in latents if len(z)], 0)
    return z.mean(0), z.std(0).clamp_min(1e-4)
