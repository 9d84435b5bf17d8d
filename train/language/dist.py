"""torchrun / DistributedDataParallel for the language trainers.

Launched by ``torchrun --nproc-per-node N -m rgd.cli train ...`` each rank joins a process
group (gloo on CPU, nccl on GPU), wraps its module in DDP (gradients averaged in backward),
computes its shard of every global batch, and only rank 0 writes files. Without torchrun
everything here is the identity and the module is used as is.
"""

from __future__ import annotations

import datetime as dt
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch import nn


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.world > 1


def _device(pref: str, local_rank: int) -> torch.device:
    if pref == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device cuda requested but CUDA is not available")
    if pref in ("cuda", "auto") and torch.cuda.is_available():
        torch.cuda.set_device(local_rank)
        return torch.device("cuda", local_rank)
    return torch.device("cpu")


def init_distributed(device: str = "auto") -> DistInfo:
    """Join torchrun's process group if launched by it (idempotent)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    dev = _device(device, local)
    if world <= 1:
        return DistInfo(device=dev)
    if not dist.is_initialized():
        backend = "nccl" if dev.type == "cuda" else "gloo"
        dist.init_process_group(backend, timeout=dt.timedelta(minutes=60))
    return DistInfo(dist.get_rank(), dist.get_world_size(), local, dev)


def wrap(module: nn.Module, info: DistInfo) -> nn.Module:
    """DDP around ``module`` under torchrun (broadcasts rank 0's weights), else ``module``."""
    if not info.active:
        return module
    from torch.nn.parallel import DistributedDataParallel as DDP

    ids = [info.device.index] if info.device.type == "cuda" else None
    return DDP(module, device_ids=ids, broadcast_buffers=False)


def all_mean(values: dict[str, float], info: DistInfo) -> dict[str, float]:
    """Mean of scalar logs over ranks (every rank must call it with the same keys)."""
    if not info.active or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=info.device)
    dist.all_reduce(t)
    return {k: float(v) / info.world for k, v in zip(keys, t.tolist(), strict=True)}


def any_rank(flag: bool, info: DistInfo) -> bool:
    """True on every rank if it is true on one (a NaN, a SIGTERM)."""
    if not info.active:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=info.device)
    dist.all_reduce(t)
    return bool(t.item() > 0)


def barrier(info: DistInfo) -> None:
    if info.active:
        dist.barrier()


def rank0_first(info: DistInfo, fn: Callable[[], Any]) -> Any:
    """Run ``fn`` on rank 0 (e.g. build a cache), then on the others (which read it)."""
    out = fn() if info.main else None
    barrier(info)
    if not info.main:
        out = fn()
    barrier(info)
    return out


def broadcast_object(obj: Any, info: DistInfo) -> Any:
    """Rank 0's ``obj`` on every rank."""
    if not info.active:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]
