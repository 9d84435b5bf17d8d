"""What the three ``run_train_*`` functions share: threads, process group, data, the run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

from train.language.config import TrainCommon
from train.language.data import BatchPlan, LanguageData, load_data, resolve_data_dir, shard
from train.language.dist import DistInfo, init_distributed, rank0_first
from train.language.loop import Hook, Progress, Task, Trainer

C = TypeVar("C", bound=TrainCommon)


def setup(cfg: TrainCommon) -> tuple[DistInfo, LanguageData]:
    """Threads, process group, and the validated dataset (rgd-synth built once if unset)."""
    torch.set_num_threads(cfg.threads)
    info = init_distributed(cfg.device)
    root = rank0_first(info, lambda: resolve_data_dir(cfg.data, cfg.synth_preset))
    return info, load_data(Path(root), exclude_families=cfg.exclude_families)


def with_data(cfg: C, data: LanguageData, **more: Any) -> C:
    """The config as resolved for this dataset (what the run saves)."""
    return type(cfg).model_validate({**cfg.model_dump(), "data": str(data.root), **more})


def global_rows(
    plan: BatchPlan, step: int, info: DistInfo, pick: Callable[[int, np.random.Generator], Any]
) -> list[Any]:
    """``pick(item, rng)`` for every row of global batch ``step`` (in order, one rng), then
    this rank's share: each rank sees exactly the rows a single process would."""
    rng = plan.rng(step)
    rows = [pick(int(i), rng) for i in plan.indices(step)]
    keep = shard(np.arange(len(rows)), info.rank, info.world)
    return [rows[k] for k in keep]


def train(
    task: Task,
    cfg: TrainCommon,
    info: DistInfo,
    resume: bool,
    progress: Progress | None,
    hooks: list[Hook] | None,
    extra: dict | None = None,
) -> dict:
    """Run the loop and return the run's summary (what the CLI prints)."""
    run_dir = Path(cfg.out)
    trainer = Trainer(task, cfg, run_dir, info)
    resumed = trainer.start(resume)
    perf = {k: v for k, v in (extra or {}).items() if k.startswith("perf/") and v is not None}
    trainer.note(perf)
    res = trainer.run(progress, hooks)
    return {
        "kind": task.kind,
        "status": res.status,
        "step": res.step,
        "resumed": resumed,
        "last": res.last,
        "val": res.val,
        "seconds": res.seconds,
        "run_dir": str(run_dir),
        "checkpoint": str(trainer.last_ckpt) if trainer.last_ckpt else None,
        **(extra or {}),
    }
