"""Data-parallel PPO under ``torchrun``: each rank steps its own environments, gradients
(and the statistics every rank must agree on) are all-reduced over gloo, so parameters stay
identical across ranks. Without torchrun everything here is the identity."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn


@dataclass
class Dist:
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.world > 1

    def all_reduce_sum(self, t: torch.Tensor) -> torch.Tensor:
        if self.active:
            dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return t

    def mean(self, t: torch.Tensor) -> torch.Tensor:
        return self.all_reduce_sum(t) / self.world

    def sums(self, *values: float) -> list[float]:
        t = self.all_reduce_sum(torch.tensor(values, dtype=torch.float64))
        return [float(v) for v in t]

    def any(self, flag: bool) -> bool:
        return self.sums(float(flag))[0] > 0

    def gather_cat(self, t: torch.Tensor) -> torch.Tensor:
        """Concatenate equal-shaped tensors of all ranks along dim 0."""
        if not self.active:
            return t
        parts = [torch.empty_like(t) for _ in range(self.world)]
        dist.all_gather(parts, t.contiguous())
        return torch.cat(parts)

    def broadcast_module(self, module: nn.Module) -> None:
        """Rank 0's parameters and buffers everywhere (same start on every rank)."""
        if not self.active:
            return
        for t in list(module.parameters()) + list(module.buffers()):
            dist.broadcast(t.data, src=0)

    def average_gradients(self, params: list[nn.Parameter]) -> None:
        """One flat all-reduce of every gradient, divided by the world size."""
        if not self.active:
            return
        grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        flat /= self.world
        i = 0
        for p, g in zip(params, grads, strict=True):
            n = g.numel()
            p.grad = flat[i : i + n].view_as(p).clone()
            i += n

    def barrier(self) -> None:
        if self.active:
            dist.barrier()


def init_dist() -> Dist:
    """Join the torchrun process group (gloo) if launched by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    if not dist.is_initialized():
        dist.init_process_group("gloo")
    return Dist(rank=dist.get_rank(), world=dist.get_world_size())


def close_dist(d: Dist) -> None:
    """Leave the process group together: a rank that tears gloo down while its peer is still
    finishing a collective can abort (seen once in CI as ``terminate called`` on rank 1)."""
    if d.active and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()
