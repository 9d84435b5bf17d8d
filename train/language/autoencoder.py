"""``rgd train autoencoder``: the causal motion AE on random windows of normalized clips.

The AE normalizes with the dataset's Mean/Std (stored as buffers, so its decoder returns raw
features) and, each time ``model.pt`` is written, its latent mean/std are measured on the
encoded training clips: the space the generator and the student see.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from policies.autoencoder import MotionAutoencoder
from train.language.config import AutoencoderTrainConfig
from train.language.data import BatchPlan, LanguageData, crop_window
from train.language.dist import DistInfo
from train.language.loop import Hook, Progress
from train.language.models import encode_clips, latent_stats, save_model
from train.language.runner import global_rows, setup, train, with_data

VAL_JOINT_CLIPS = 8


def normalized(data: LanguageData, split: str) -> list[Tensor]:
    return [
        torch.from_numpy((c.features - data.mean) / data.std).float() for c in data.split(split)
    ]


def joints_of(raw: np.ndarray) -> np.ndarray | None:
    """22 joint positions of raw features (263 or 272 layout), None for other layouts."""
    if raw.shape[1] == 263:
        from sim.human_features import features_to_joints

        return features_to_joints(raw)
    if raw.shape[1] == 272:
        from train.data.motionmillion import mm272_to_joints

        return mm272_to_joints(raw)
    return None


class AutoencoderTask:
    kind = "autoencoder"

    def __init__(self, cfg: AutoencoderTrainConfig, data: LanguageData, info: DistInfo):
        self.cfg, self.data, self.info = cfg, data, info
        torch.manual_seed(cfg.seed)
        self.model = MotionAutoencoder(cfg.net)
        self.model.set_feature_stats(torch.from_numpy(data.mean), torch.from_numpy(data.std))
        self.train_x = normalized(data, "train")
        self.plan = BatchPlan(len(self.train_x), cfg.batch_size, cfg.seed)
        val = normalized(data, "val") if data.splits.get("val") else self.train_x[:8]
        self.val_x = val[: cfg.val_clips]
        self.hash = data.content_hash() if info.main else ""

    def batch(self, step: int) -> tuple[Tensor, Tensor]:
        w, d = self.cfg.window_frames, self.cfg.net.downsample

        def pick(i: int, rng: np.random.Generator) -> Tensor:
            a, b = crop_window(len(self.train_x[i]), w, rng, unit=d)
            return self.train_x[i][a:b]

        rows = global_rows(self.plan, step, self.info, pick)
        return self._pad(rows, w)

    def _pad(self, rows: list[Tensor], w: int) -> tuple[Tensor, Tensor]:
        dev = self.info.device
        x = torch.zeros(len(rows), w, self.cfg.net.feature_dim)
        m = torch.zeros(len(rows), w)
        for r, t in enumerate(rows):
            x[r, : len(t)], m[r, : len(t)] = t, 1.0
        return x.to(dev), m.to(dev)

    def loss(self, model: nn.Module, batch, gen: torch.Generator) -> dict[str, Tensor]:
        x, m = batch
        return model.loss(x, m, generator=gen)

    def samples(self, batch) -> int:
        return int(batch[0].shape[0])

    def validate(self, model: nn.Module) -> dict[str, float]:
        w = 4 * self.cfg.window_frames
        d = self.cfg.net.downsample
        rows = [t[: min(w, len(t) - len(t) % d)] for t in self.val_x]
        x, m = self._pad(rows, max(len(r) for r in rows))
        out = model.loss(x, m, generator=torch.Generator(self.info.device).manual_seed(0))
        vals = {f"val/{k}": float(v) for k, v in out.items()}
        err = self._joint_error(model, rows[:VAL_JOINT_CLIPS])
        if err is not None:
            vals["val/joint_err_m"] = err
        return vals

    def _joint_error(self, model: MotionAutoencoder, rows: list[Tensor]) -> float | None:
        errs = []
        for t in rows:
            rec = model(t[None].to(self.info.device))[0].cpu()
            a = joints_of(model.denormalize(t).numpy())
            b = joints_of(model.denormalize(rec).numpy())
            if a is None or b is None:
                return None
            errs.append(float(np.linalg.norm(a - b, axis=-1).mean()))
        return float(np.mean(errs))

    def write_model(self, model: nn.Module, run_dir: Path, step: int, complete: bool) -> None:
        ae = model
        z = encode_clips(ae, self.train_x[: self.cfg.stats_clips], raw=True)
        mean, std = latent_stats(z)
        ae.set_latent_stats(mean, std)
        save_model(
            run_dir, self.kind, ae, self.cfg.net, step=step, complete=complete,
            train_config=self.cfg.model_dump(mode="json"), data_root=str(self.data.root),
            data_hash=self.hash, data_format=self.data.format, fps=self.data.fps,
        )  # fmt: skip


def run_train_autoencoder(
    cfg: AutoencoderTrainConfig,
    resume: bool = False,
    progress: Progress | None = None,
    hooks: list[Hook] | None = None,
) -> dict:
    """Train (or resume) the autoencoder run ``cfg.out``; returns the run's summary."""
    info, data = setup(cfg)
    net = cfg.net.model_copy(update={"feature_dim": data.feature_dim})
    cfg = with_data(cfg, data, net=net.model_dump())
    task = AutoencoderTask(cfg, data, info)
    return train(task, cfg, info, resume, progress, hooks, {"data": str(data.root)})
