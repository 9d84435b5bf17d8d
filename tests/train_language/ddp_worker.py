"""Run by ``torchrun --nproc-per-node 2`` from ``test_ddp``: a few autoencoder steps on the
tiny library; each rank saves the weights it ends with (rank<r>.pt) for the test to compare."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from tests.train_language.conftest import small
from train.language.autoencoder import run_train_autoencoder


def main(data: str, out: str) -> None:
    torch.set_num_threads(1)
    rank = int(__import__("os").environ["RANK"])
    cfg = small("train.autoencoder", Path(out) / "run", data, steps=4, batch_size=8,
                window_frames=32)  # fmt: skip

    def keep(step: int, model: torch.nn.Module) -> None:
        if step == cfg.steps:
            torch.save({k: v.detach().clone() for k, v in model.state_dict().items()},
                       Path(out) / f"rank{rank}.pt")  # fmt: skip

    run_train_autoencoder(cfg, hooks=[keep])


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
