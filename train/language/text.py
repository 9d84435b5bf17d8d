"""Frozen MiniLM features of every caption, computed once per run and cached on disk.

The pooled embedding is computed exactly as the daemon's ``FrozenTextEncoder`` computes it
(same tokenizer limit), so the generator trains on the inputs it gets at run time. Token
states (for the evaluator's text encoder and for cross-attention) are kept in float16, padded
to the longest caption.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import torch
from torch import Tensor

from train.language.dist import DistInfo, rank0_first

ENCODER_MAX_TOKENS = 64  # the artifact's text_encoder.max_tokens (policies.text_encoder)


@dataclass
class TextBank:
    """Features of distinct captions: ``pooled`` [U, 384]; ``tokens`` [U, L, 384] fp16 and
    ``mask`` [U, L] when token states were asked for."""

    texts: list[str]
    pooled: Tensor
    tokens: Tensor | None = None
    mask: Tensor | None = None
    seconds: float = 0.0

    def __post_init__(self) -> None:
        self.index = {t: i for i, t in enumerate(self.texts)}

    def ids(self, texts: list[str]) -> Tensor:
        return torch.tensor([self.index[t] for t in texts], dtype=torch.long)

    def features(self, ids: Tensor, device: torch.device) -> tuple[Tensor, Tensor, Tensor]:
        """(pooled, token states float32, mask) rows ``ids``, trimmed to their longest."""
        pooled = self.pooled[ids].to(device)
        if self.tokens is None or self.mask is None:
            raise ValueError("this text bank holds no token states")
        mask = self.mask[ids]
        width = max(1, int(mask.sum(1).max()))
        return pooled, self.tokens[ids, :width].float().to(device), mask[:, :width].to(device)


@lru_cache(maxsize=1)
def frozen_encoder():
    """One MiniLM per process (loading it takes seconds; it is frozen, so sharing is safe)."""
    from policies.text_encoder import FrozenTextEncoder

    return FrozenTextEncoder(max_tokens=ENCODER_MAX_TOKENS)


def encode_texts(texts: list[str], with_tokens: bool, batch: int = 128) -> TextBank:
    """Run the frozen encoder over ``texts`` (distinct, in order)."""
    from policies.text_encoder import TEXT_DIM

    t0 = time.perf_counter()
    enc = frozen_encoder()
    pooled = torch.zeros(len(texts), TEXT_DIM)
    parts: list[tuple[Tensor, Tensor]] = []
    for s in range(0, len(texts), batch):
        p, states, mask = enc.encode_batch(texts[s : s + batch])
        pooled[s : s + len(p)] = p
        if with_tokens:
            parts.append((states.half(), mask))
    bank = TextBank(list(texts), pooled)
    if with_tokens:
        width = max(m.shape[1] for _, m in parts) if parts else 1
        bank.tokens = torch.zeros(len(texts), width, TEXT_DIM, dtype=torch.float16)
        bank.mask = torch.zeros(len(texts), width, dtype=torch.bool)
        s = 0
        for states, mask in parts:
            n, w = mask.shape
            bank.tokens[s : s + n, :w], bank.mask[s : s + n, :w] = states, mask
            s += n
    bank.seconds = time.perf_counter() - t0
    return bank


def _key(texts: list[str], with_tokens: bool) -> str:
    from policies.text_encoder import weights_sha256

    h = hashlib.sha256(f"{ENCODER_MAX_TOKENS}:{with_tokens}:{weights_sha256()}".encode())
    h.update("\n".join(texts).encode())
    return h.hexdigest()


def cached_text_bank(path: Path, texts: list[str], with_tokens: bool, info: DistInfo) -> TextBank:
    """The bank of ``texts`` from ``path`` if it matches, else encoded (rank 0) and saved."""
    key = _key(texts, with_tokens)

    def load_or_make() -> TextBank:
        if path.is_file():
            st = torch.load(path, weights_only=False)
            if st.get("key") == key:
                return TextBank(st["texts"], st["pooled"], st["tokens"], st["mask"], 0.0)
        if not info.main:
            raise RuntimeError(f"{path}: rank 0 did not write the text cache")
        bank = encode_texts(texts, with_tokens)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        torch.save(
            {"key": key, "texts": bank.texts, "pooled": bank.pooled, "tokens": bank.tokens,
             "mask": bank.mask}, tmp,
        )  # fmt: skip
        tmp.replace(path)
        return bank

    return rank0_first(info, load_or_make)


def distinct_captions(*clip_lists) -> list[str]:
    """Every caption of the clips, once, in first-seen order."""
    seen: dict[str, None] = {}
    for clips in clip_lists:
        for c in clips:
            for t in c.captions:
                seen.setdefault(t, None)
    return list(seen)
