"""``rgd train generator``: the masked-autoregressive generator on the trained AE's latents.

The dataset is encoded once by the autoencoder run's ``model.pt`` (at ``latent_offsets``
frame offsets, the usual crop augmentation of motion generators) and every caption once by
the frozen MiniLM; both are cached in the run folder and reused when they still match.
A clip longer than ``max_tokens`` gives a random window of that many tokens per step.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from policies.generator import MaskedAutoregressiveGenerator
from train.language.autoencoder import normalized
from train.language.config import GeneratorTrainConfig
from train.language.data import BatchPlan, DataError, LanguageData
from train.language.dist import DistInfo, rank0_first
from train.language.loop import Hook, Progress
from train.language.models import MODEL_FILE, encode_clips, load_autoencoder, save_model
from train.language.runner import global_rows, setup, train, with_data
from train.language.text import cached_text_bank, distinct_captions
from train.language.typos import typo_variants

CACHE_DIR = "cache"
VAL_ROWS = 256


class LatentSet:
    """Normalized latents of clips at several frame offsets, with their clip index."""

    def __init__(self, latents: list[Tensor], clip_of: list[int], seconds: float = 0.0):
        self.latents, self.clip_of, self.seconds = latents, clip_of, seconds

    def __len__(self) -> int:
        return len(self.latents)


def encode_split(ae, data: LanguageData, split: str, offsets: int) -> LatentSet:
    feats = normalized(data, split)
    t0 = time.perf_counter()
    lat: list[Tensor] = []
    clip_of: list[int] = []
    for o in range(offsets):
        z = encode_clips(ae, feats, offset=o)
        for i, zi in enumerate(z):
            if len(zi):
                lat.append(zi)
                clip_of.append(i)
    return LatentSet(lat, clip_of, time.perf_counter() - t0)


def cached_latents(
    path: Path, ae_file: Path, data: LanguageData, split: str, offsets: int, info: DistInfo
) -> LatentSet:
    """Latents of ``split`` from ``path`` if made by the same AE file and data, else
    encoded (rank 0) and saved."""
    h = hashlib.sha256(ae_file.read_bytes())
    h.update(f"{data.root}:{split}:{offsets}:{len(data.split(split))}".encode())
    for c in data.split(split):
        h.update(c.name.encode())
    key = h.hexdigest()

    def load_or_make() -> LatentSet:
        if path.is_file():
            st = torch.load(path, weights_only=False)
            if st.get("key") == key:
                return LatentSet(st["latents"], st["clip_of"])
        if not info.main:
            raise RuntimeError(f"{path}: rank 0 did not write the latent cache")
        ae, _ = load_autoencoder(ae_file.parent)
        ls = encode_split(ae, data, split, offsets)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        torch.save({"key": key, "latents": ls.latents, "clip_of": ls.clip_of}, tmp)
        tmp.replace(path)
        return ls

    return rank0_first(info, load_or_make)


class GeneratorTask:
    kind = "generator"

    def __init__(self, cfg: GeneratorTrainConfig, data: LanguageData, info: DistInfo):
        self.cfg, self.data, self.info = cfg, data, info
        run = Path(cfg.out)
        ae_dir = Path(cfg.autoencoder)
        self.ae, self.ae_state = load_autoencoder(ae_dir)
        if self.ae.feature_dim != data.feature_dim:
            raise DataError(
                f"{ae_dir / MODEL_FILE}: autoencoder of {self.ae.feature_dim} features, the "
                f"data {data.root} has {data.feature_dim}"
            )
        if self.ae.latent_dim != cfg.net.token_dim:
            raise ValueError(f"AE latent {self.ae.latent_dim} != token_dim {cfg.net.token_dim}")
        ae_file = ae_dir / MODEL_FILE
        t0 = time.perf_counter()
        self.train_set = cached_latents(
            run / CACHE_DIR / "latents_train.pt", ae_file, data, "train", cfg.latent_offsets, info
        )
        has_val = bool(data.splits.get("val"))
        vsplit = "val" if has_val else "train"
        self.val_set = cached_latents(
            run / CACHE_DIR / f"latents_{vsplit}.pt", ae_file, data, vsplit, 1, info
        )
        self.encode_seconds = time.perf_counter() - t0
        self.train_clips, self.val_clips = data.split("train"), data.split(vsplit)
        texts = distinct_captions(self.train_clips, self.val_clips)
        self.typos = (
            typo_variants(distinct_captions(self.train_clips), cfg.caption_typo_variants, cfg.seed)
            if cfg.caption_typo_prob > 0
            else {}
        )
        texts = list(dict.fromkeys(texts + [v for vs in self.typos.values() for v in vs]))
        self.text = cached_text_bank(
            run / CACHE_DIR / "text.pt", texts, cfg.net.cross_attention, info
        )
        torch.manual_seed(cfg.seed)
        self.model = MaskedAutoregressiveGenerator(cfg.net)
        if not cfg.net.cross_attention:  # only cross-attention reads it: no gradient, and DDP
            self.model.null_ctx.requires_grad_(False)  # must not wait for one
        self.plan = BatchPlan(len(self.train_set), cfg.batch_size, cfg.seed)
        self.hash = data.content_hash() if info.main else ""

    # ---- batches ---------------------------------------------------------------------------

    def _row(self, lat: Tensor, caps: list[str], rng: np.random.Generator) -> tuple[Tensor, str]:
        n = self.cfg.net.max_tokens
        if len(lat) > n:
            s = int(rng.integers(0, len(lat) - n + 1))
            lat = lat[s : s + n]
        return lat, caps[int(rng.integers(len(caps)))]

    def batch(self, step: int) -> dict:
        ts = self.train_set

        def pick(i: int, rng: np.random.Generator):
            lat, cap = self._row(ts.latents[i], self.train_clips[ts.clip_of[i]].captions, rng)
            return lat, self._maybe_misspell(cap, rng)

        return self._collate(global_rows(self.plan, step, self.info, pick))

    def _maybe_misspell(self, cap: str, rng: np.random.Generator) -> str:
        """``cap`` or, with ``caption_typo_prob``, one of its misspelled copies (draws nothing
        when the option is off, so runs without it keep their batches)."""
        p = self.cfg.caption_typo_prob
        if p <= 0 or rng.random() >= p or not self.typos.get(cap):
            return cap
        return self.typos[cap][int(rng.integers(len(self.typos[cap])))]

    def _collate(self, rows: list[tuple[Tensor, str]]) -> dict:
        dev = self.info.device
        lengths = torch.tensor([len(z) for z, _ in rows])
        x = torch.zeros(len(rows), int(lengths.max()), self.cfg.net.token_dim)
        for r, (z, _) in enumerate(rows):
            x[r, : len(z)] = z
        ids = self.text.ids([t for _, t in rows])
        out = {"latents": x.to(dev), "lengths": lengths.to(dev)}
        if self.cfg.net.cross_attention:
            out["pooled"], out["ctx"], out["ctx_mask"] = self.text.features(ids, dev)
        else:
            out["pooled"] = self.text.pooled[ids].to(dev)
        return out

    def loss(self, model: nn.Module, batch: dict, gen: torch.Generator) -> dict[str, Tensor]:
        return model.training_loss(
            batch["latents"], batch["lengths"], batch["pooled"], batch.get("ctx"),
            batch.get("ctx_mask"), generator=gen,
        )  # fmt: skip

    def samples(self, batch: dict) -> int:
        return int(batch["latents"].shape[0])

    # ---- validation / model file -----------------------------------------------------------

    def validate(self, model: nn.Module) -> dict[str, float]:
        """Held-out loss at fixed masks and noise (seeded), plus length accuracy."""
        vs = self.val_set
        rng = np.random.default_rng(0)
        idx = rng.permutation(len(vs))[:VAL_ROWS]
        rows = [self._row(vs.latents[i], self.val_clips[vs.clip_of[i]].captions, rng) for i in idx]
        sums: dict[str, float] = {}
        n = 0
        for s in range(0, len(rows), 64):
            b = self._collate(rows[s : s + 64])
            g = torch.Generator(self.info.device).manual_seed(s)
            out = self.loss(model, b, g)
            k = len(b["lengths"])
            for key, v in out.items():
                sums[key] = sums.get(key, 0.0) + float(v) * k
            pred = model.predict_length(b["pooled"])
            err = (pred - b["lengths"]).abs().float()
            sums["length_abs_err_tokens"] = sums.get("length_abs_err_tokens", 0.0) + float(
                err.sum()
            )
            n += k
        return {f"val/{k}": v / n for k, v in sums.items()}

    def write_model(self, model: nn.Module, run_dir: Path, step: int, complete: bool) -> None:
        st = self.ae_state
        save_model(
            run_dir, self.kind, model, self.cfg.net, step=step, complete=complete,
            train_config=self.cfg.model_dump(mode="json"), data_root=str(self.data.root),
            data_hash=self.hash, data_format=self.data.format, fps=self.data.fps,
            autoencoder={k: st[k] for k in ("kind", "net", "state_dict", "step", "complete",
                                           "data_hash")}
            | {"path": str(self.cfg.autoencoder), "train_config": st.get("train_config", {})},
        )  # fmt: skip


def run_train_generator(
    cfg: GeneratorTrainConfig,
    resume: bool = False,
    progress: Progress | None = None,
    hooks: list[Hook] | None = None,
) -> dict:
    """Train (or resume) the generator run ``cfg.out`` on the AE run ``cfg.autoencoder``."""
    info, data = setup(cfg)
    cfg = with_data(cfg, data)
    task = GeneratorTask(cfg, data, info)
    extra = {
        "data": str(data.root),
        "perf/encode_clips_per_s": _rate(len(task.train_set), task.train_set.seconds),
        "perf/text_captions_per_s": _rate(len(task.text.texts), task.text.seconds),
    }
    return train(task, cfg, info, resume, progress, hooks, extra)


def _rate(n: int, seconds: float) -> float | None:
    """Throughput of a cache build (None when the cache was reused)."""
    return round(n / seconds, 1) if seconds > 0 else None
