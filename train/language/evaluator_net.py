"""The text-motion evaluator: Guo et al.'s two encoders, adapted to rgd's features.

* Motion: raw features without the foot contacts, normalized by the evaluator's *own*
  mean/std (measured on its training split), a 4x-downsampling conv encoder (Guo's movement
  encoder) and a bi-GRU whose final states give the embedding.
* Text: a bi-GRU over the frozen MiniLM token states, joined with the pooled sentence
  embedding.

Both embeddings are L2-normalized, so Euclidean distance (what R-precision, MM-Dist, FID and
Diversity use) ranks exactly as cosine similarity. Training is symmetric InfoNCE over the
batch; captions nearly identical to the positive one (MiniLM cosine above a threshold) are
not used as negatives, since rgd-synth repeats sentences across clips.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.utils.rnn import pack_padded_sequence

from train.language.config import EvaluatorNetConfig

TEXT_DIM = 384
FOOT_CONTACT_263 = slice(259, 263)


def kept_dims(feature_dim: int, drop_foot_contacts: bool) -> list[int]:
    """Feature indices the evaluator reads (HumanML3D's foot contacts left out)."""
    if feature_dim == 263 and drop_foot_contacts:
        return list(range(FOOT_CONTACT_263.start))
    return list(range(feature_dim))


def _last_states(gru: nn.GRU, x: Tensor, lengths: Tensor) -> Tensor:
    packed = pack_padded_sequence(x, lengths.cpu().clamp_min(1), batch_first=True,
                                  enforce_sorted=False)  # fmt: skip
    _, h = gru(packed)  # [2, B, H]
    return torch.cat([h[0], h[1]], dim=-1)


class MotionEncoder(nn.Module):
    def __init__(self, in_dim: int, cfg: EvaluatorNetConfig):
        super().__init__()
        w, h = cfg.conv_width, cfg.motion_hidden
        self.conv = nn.Sequential(
            nn.Conv1d(in_dim, w, 4, 2, 1), nn.Dropout(cfg.dropout), nn.LeakyReLU(0.2),
            nn.Conv1d(w, w, 4, 2, 1), nn.Dropout(cfg.dropout), nn.LeakyReLU(0.2),
        )  # fmt: skip
        self.inp = nn.Linear(w, h)
        self.gru = nn.GRU(h, h, batch_first=True, bidirectional=True)
        self.out = nn.Sequential(
            nn.Linear(2 * h, h), nn.LayerNorm(h), nn.LeakyReLU(0.2), nn.Linear(h, cfg.embed_dim)
        )

    def forward(self, x: Tensor, lengths: Tensor) -> Tensor:
        """x [B, T, D] normalized (T a multiple of 4), lengths [B] frames -> [B, E]."""
        h = self.conv(x.transpose(1, 2)).transpose(1, 2)
        return self.out(_last_states(self.gru, self.inp(h), lengths // 4))


class TextEncoder(nn.Module):
    def __init__(self, cfg: EvaluatorNetConfig):
        super().__init__()
        h = cfg.text_hidden
        self.inp = nn.Linear(TEXT_DIM, h)
        self.gru = nn.GRU(h, h, batch_first=True, bidirectional=True)
        self.pooled = nn.Linear(TEXT_DIM, h)
        self.drop = nn.Dropout(cfg.dropout)
        self.out = nn.Sequential(
            nn.Linear(3 * h, h), nn.LayerNorm(h), nn.LeakyReLU(0.2), nn.Linear(h, cfg.embed_dim)
        )

    def forward(self, pooled: Tensor, tokens: Tensor, mask: Tensor) -> Tensor:
        states = _last_states(self.gru, self.drop(self.inp(tokens)), mask.sum(1))
        return self.out(torch.cat([states, self.pooled(pooled)], dim=-1))


class TextMotionEvaluator(nn.Module):
    """Embeds (text, motion) pairs into one space; see the module docstring."""

    def __init__(self, cfg: EvaluatorNetConfig, feature_dim: int):
        super().__init__()
        self.cfg, self.feature_dim = cfg, feature_dim
        keep = kept_dims(feature_dim, cfg.drop_foot_contacts)
        self.register_buffer("keep", torch.tensor(keep, dtype=torch.long))
        self.register_buffer("feat_mean", torch.zeros(len(keep)))
        self.register_buffer("feat_std", torch.ones(len(keep)))
        self.motion = MotionEncoder(len(keep), cfg)
        self.text = TextEncoder(cfg)

    def set_stats(self, mean: Tensor, std: Tensor) -> None:
        """The evaluator's own normalization, over the kept dimensions."""
        self.feat_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.feat_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(1e-6))

    def embed_motion(self, raw: Tensor, lengths: Tensor) -> Tensor:
        """Raw features [B, T, D] (padded, T % 4 == 0), lengths [B] frames -> unit [B, E]."""
        x = (raw[..., self.keep] - self.feat_mean) / self.feat_std
        pad = torch.arange(x.shape[1], device=x.device)[None] >= lengths[:, None]
        x = x.masked_fill(pad[..., None], 0.0)
        return F.normalize(self.motion(x, lengths), dim=-1)

    def embed_text(self, pooled: Tensor, tokens: Tensor, mask: Tensor) -> Tensor:
        return F.normalize(self.text(pooled, tokens, mask), dim=-1)

    def loss(self, batch: dict) -> dict[str, Tensor]:
        """Symmetric InfoNCE with near-duplicate captions removed from the negatives."""
        t = self.embed_text(batch["pooled"], batch["tokens"], batch["mask"])
        m = self.embed_motion(batch["motion"], batch["lengths"])
        logits = t @ m.T / self.cfg.temperature
        sim = batch["pooled"] @ batch["pooled"].T
        eye = torch.eye(len(t), dtype=torch.bool, device=t.device)
        logits = logits.masked_fill((sim > self.cfg.negative_threshold) & ~eye, float("-inf"))
        target = torch.arange(len(t), device=t.device)
        l_tm = F.cross_entropy(logits, target)
        l_mt = F.cross_entropy(logits.T, target)
        with torch.no_grad():
            acc = (logits.argmax(1) == target).float().mean()
            pos = (t * m).sum(-1).mean()
        return {"loss": 0.5 * (l_tm + l_mt), "top1": acc, "pos_cosine": pos}
