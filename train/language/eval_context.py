"""What one generation evaluation loads once and the helpers that use it: the generator
and its autoencoder, the evaluator, the clips, the MiniLM features of every text; batched
generation, decoding and evaluator embeddings."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from train.language.config import EvalGenerationConfig
from train.language.data import Clip, DataError, LanguageData, load_data, resolve_data_dir
from train.language.evaluator import collate_motion, load_evaluator, text_batch
from train.language.evaluator_net import TextMotionEvaluator
from train.language.generalization import PROMPTS
from train.language.models import decode_latents, encode_clips, load_generator
from train.language.sampling import generate_batch
from train.language.text import TextBank, distinct_captions, encode_texts


@dataclass
class Ctx:
    """Everything one evaluation uses, loaded once."""

    cfg: EvalGenerationConfig
    gen: torch.nn.Module
    ae: torch.nn.Module
    ev: TextMotionEvaluator
    data: LanguageData
    items: list[Clip]
    reference: list[Clip]
    bank: TextBank
    device: torch.device
    gen_state: dict = field(default_factory=dict)
    gen_seconds: float = 0.0
    gen_count: int = 0

    def tokens_of(self, clip: Clip) -> int:
        """Tokens generated for a clip: its length at the token rate, capped by the model
        and by what the evaluator reads."""
        ds = self.ae.downsample
        cap = min(self.gen.max_tokens, self.ev.cfg.max_frames // ds)
        return max(1, min(len(clip.features) // ds, cap))


def load_context(cfg: EvalGenerationConfig) -> Ctx:
    dev = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    gen, ae, gst = load_generator(cfg.generator)
    ev, _ = load_evaluator(cfg.evaluator)
    root = resolve_data_dir(cfg.data or gst["data_root"])
    splits = tuple(dict.fromkeys((cfg.split, cfg.reference_split, "train")))
    data = load_data(root, splits=splits, need=(cfg.split,))
    for what, dim in (("generator's autoencoder", ae.feature_dim), ("evaluator", ev.feature_dim)):
        if dim != data.feature_dim:
            raise DataError(f"{root}: {data.feature_dim} features, the {what} expects {dim}")
    items = data.split(cfg.split)[: cfg.max_items]
    ref_split = cfg.reference_split if data.splits.get(cfg.reference_split) else "train"
    reference = data.split(ref_split)
    texts = distinct_captions(items) + [p.text for p in PROMPTS]
    bank = encode_texts(list(dict.fromkeys(texts)), with_tokens=True)
    return Ctx(cfg, gen.to(dev), ae.to(dev), ev.to(dev), data, items, reference, bank, dev, gst)


# ---- embeddings and generation ----------------------------------------------------------------


@torch.no_grad()
def embed_motions(ctx: Ctx, raws: list[np.ndarray], batch: int = 64) -> np.ndarray:
    out = []
    for s in range(0, len(raws), batch):
        x, n = collate_motion(raws[s : s + batch], ctx.device)
        out.append(ctx.ev.embed_motion(x, n).cpu().numpy())
    return np.concatenate(out).astype(np.float64)


@torch.no_grad()
def embed_texts(ctx: Ctx, texts: list[str], batch: int = 256) -> np.ndarray:
    out = []
    for s in range(0, len(texts), batch):
        b = text_batch(ctx.bank, texts[s : s + batch], ctx.device)
        out.append(ctx.ev.embed_text(b["pooled"], b["tokens"], b["mask"]).cpu().numpy())
    return np.concatenate(out).astype(np.float64)


@torch.no_grad()
def generate(ctx: Ctx, texts: list[str], lengths: list[int], seed: tuple[int, ...]) -> list:
    """Raw features of generated motions (one per text, ``lengths`` in tokens)."""
    cfg, out = ctx.cfg, []
    t0 = time.perf_counter()
    for k, s in enumerate(range(0, len(texts), cfg.gen_batch)):
        ids = ctx.bank.ids(texts[s : s + cfg.gen_batch])
        n = torch.tensor(lengths[s : s + cfg.gen_batch])
        g = torch.Generator().manual_seed(_seed(*seed, k))
        noise = torch.randn(len(ids), int(n.max()), ctx.gen.token_dim, generator=g)
        kw = {}
        if ctx.gen.cfg.cross_attention:
            _, kw["ctx"], kw["ctx_mask"] = ctx.bank.features(ids, ctx.device)
        z = generate_batch(
            ctx.gen, ctx.bank.pooled[ids].to(ctx.device), n, noise.to(ctx.device),
            cfg_scale=cfg.cfg_scale, steps=cfg.sampling_steps, order=cfg.order, order_gen=g,
            temperature=cfg.temperature,
            **kw,
        )  # fmt: skip
        out += [x.numpy() for x in decode_latents(ctx.ae, z, n)]
    ctx.gen_seconds += time.perf_counter() - t0
    ctx.gen_count += len(texts)
    return out


def _seed(*key: int) -> int:
    return int(np.random.SeedSequence(list(key)).generate_state(1, dtype=np.uint64)[0] % 2**62)


def gt_motions(ctx: Ctx, clips: list[Clip]) -> list[np.ndarray]:
    ds = ctx.ae.downsample
    return [c.features[: ctx.tokens_of(c) * ds] for c in clips]


@torch.no_grad()
def reconstructions(ctx: Ctx, raws: list[np.ndarray]) -> list[np.ndarray]:
    """GT clips encoded and decoded by the generator's autoencoder."""
    ae = ctx.ae
    x = [ae.normalize(torch.from_numpy(r).to(ctx.device)) for r in raws]
    z = encode_clips(ae, x)
    out = []
    for s in range(0, len(z), 64):
        part = z[s : s + 64]
        n = torch.tensor([len(zi) for zi in part])
        pad = torch.zeros(len(part), int(n.max()), ae.latent_dim)
        for i, zi in enumerate(part):
            pad[i, : len(zi)] = zi
        out += [x.numpy() for x in decode_latents(ae, pad, n)]
    return out


@dataclass
class Embedded:
    """Fixed embeddings: GT and reconstruction of the evaluated clips, and the reference."""

    gt: np.ndarray
    rec: np.ndarray
    ref: np.ndarray
    families: list[str | None]
    ref_families: list[str | None]
