"""``rgd train evaluator``: the contrastive text-motion evaluator behind the metrics.

It sees raw features (its own mean/std, foot contacts left out) and the frozen MiniLM token
states, never the autoencoder, so it judges generated and ground-truth motion alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from train.data.humanml3d import FeatureStats
from train.language.config import EvaluatorNetConfig, EvaluatorTrainConfig
from train.language.data import BatchPlan, Clip, LanguageData, crop_window
from train.language.dist import DistInfo
from train.language.evaluator_net import TextMotionEvaluator, kept_dims
from train.language.loop import Hook, Progress
from train.language.metrics import r_precision
from train.language.models import read_model, save_model
from train.language.runner import global_rows, setup, train, with_data
from train.language.text import TextBank, cached_text_bank, distinct_captions

UNIT = 4  # motion lengths are multiples of the conv encoder's downsampling


def feature_groups(feature_dim: int, kept: int) -> dict[str, slice] | None:
    """Groups sharing one std (HumanML3D's convention) for the kept dimensions."""
    if feature_dim == 263:
        from sim.human_features import FEATURE_GROUPS

        return {k: v for k, v in FEATURE_GROUPS.items() if v.stop <= kept}
    if feature_dim == 272:
        from train.data.motionmillion import MM_GROUPS

        return dict(MM_GROUPS)
    return {f"d{i}": slice(i, i + 1) for i in range(kept)}


def evaluator_stats(clips: list[Clip], keep: list[int], feature_dim: int):
    fs = FeatureStats(len(keep))
    for c in clips:
        fs.add(c.features[:, keep])
    return fs.finish(feature_groups(feature_dim, len(keep)))


def collate_motion(rows: list[np.ndarray], device: torch.device) -> tuple[Tensor, Tensor]:
    """Raw clips -> padded [B, T, D] (T a multiple of 4) and lengths [B] frames."""
    lengths = torch.tensor([len(r) for r in rows])
    t = int(lengths.max())
    x = torch.zeros(len(rows), t + (-t) % UNIT, rows[0].shape[1])
    for i, r in enumerate(rows):
        x[i, : len(r)] = torch.from_numpy(r)
    return x.to(device), lengths.to(device)


def text_batch(bank: TextBank, texts: list[str], device: torch.device) -> dict[str, Tensor]:
    pooled, tokens, mask = bank.features(bank.ids(texts), device)
    return {"pooled": pooled, "tokens": tokens, "mask": mask}


class EvaluatorTask:
    kind = "evaluator"

    def __init__(self, cfg: EvaluatorTrainConfig, data: LanguageData, info: DistInfo):
        self.cfg, self.data, self.info = cfg, data, info
        self.train_clips = data.split("train")
        self.val_clips = data.splits.get("val") or self.train_clips[:64]
        texts = distinct_captions(self.train_clips, self.val_clips)
        self.text = cached_text_bank(Path(cfg.out) / "cache" / "text.pt", texts, True, info)
        torch.manual_seed(cfg.seed)
        self.model = TextMotionEvaluator(cfg.net, data.feature_dim)
        keep = kept_dims(data.feature_dim, cfg.net.drop_foot_contacts)
        mean, std = evaluator_stats(self.train_clips, keep, data.feature_dim)
        self.model.set_stats(torch.from_numpy(mean), torch.from_numpy(std))
        self.plan = BatchPlan(len(self.train_clips), cfg.batch_size, cfg.seed)
        self.hash = data.content_hash() if info.main else ""

    def _pick(self, clip: Clip, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        a, b = crop_window(len(clip.features), self.cfg.net.max_frames, rng, unit=UNIT)
        return clip.features[a:b], clip.captions[int(rng.integers(len(clip.captions)))]

    def batch(self, step: int) -> dict:
        rows = global_rows(self.plan, step, self.info,
                           lambda i, rng: self._pick(self.train_clips[i], rng))  # fmt: skip
        return self._collate(rows)

    def _collate(self, rows: list[tuple[np.ndarray, str]]) -> dict:
        dev = self.info.device
        motion, lengths = collate_motion([m for m, _ in rows], dev)
        return {"motion": motion, "lengths": lengths, **text_batch(self.text, [t for _, t in rows],
                                                                     dev)}  # fmt: skip

    def loss(self, model: nn.Module, batch: dict, gen: torch.Generator) -> dict[str, Tensor]:
        return model.loss(batch)

    def samples(self, batch: dict) -> int:
        return int(batch["motion"].shape[0])

    def validate(self, model: nn.Module) -> dict[str, float]:
        """R-precision and MM-Dist on the validation split (first caption, whole clip)."""
        rng = np.random.default_rng(0)
        rows = [self._pick(c, rng) for c in self.val_clips]
        t_emb, m_emb = [], []
        for s in range(0, len(rows), 64):
            b = self._collate(rows[s : s + 64])
            t_emb.append(model.embed_text(b["pooled"], b["tokens"], b["mask"]).cpu().numpy())
            m_emb.append(model.embed_motion(b["motion"], b["lengths"]).cpu().numpy())
        t, m = np.concatenate(t_emb), np.concatenate(m_emb)
        perm = rng.permutation(len(t))
        pool = min(32, len(t))
        top, mm, _ = r_precision(t[perm], m[perm], batch=pool)
        return {"val/r_precision_top1": float(top[0]), "val/r_precision_top3": float(top[2]),
                "val/mm_dist": mm, "val/pool": float(pool)}  # fmt: skip

    def write_model(self, model: nn.Module, run_dir: Path, step: int, complete: bool) -> None:
        save_model(
            run_dir, self.kind, model, self.cfg.net, step=step, complete=complete,
            feature_dim=self.data.feature_dim, train_config=self.cfg.model_dump(mode="json"),
            data_root=str(self.data.root), data_hash=self.hash, fps=self.data.fps,
        )  # fmt: skip


def load_evaluator(run_dir: str | Path) -> tuple[TextMotionEvaluator, dict]:
    st = read_model(run_dir, "evaluator")
    ev = TextMotionEvaluator(EvaluatorNetConfig.model_validate(st["net"]), st["feature_dim"])
    ev.load_state_dict(st["state_dict"])
    return ev.eval(), st


def run_train_evaluator(
    cfg: EvaluatorTrainConfig,
    resume: bool = False,
    progress: Progress | None = None,
    hooks: list[Hook] | None = None,
) -> dict:
    """Train (or resume) the evaluator run ``cfg.out``."""
    info, data = setup(cfg)
    cfg = with_data(cfg, data)
    task = EvaluatorTask(cfg, data, info)
    return train(task, cfg, info, resume, progress, hooks, {"data": str(data.root)})
