"""Run by ``torchrun --nproc-per-node 2`` from ``test_torchrun``: two teacher iterations per
rank, then checks that parameters are identical across ranks while the ranks' rollouts are
their own. Rank 0 writes the verdict to ``OUT/dist.json``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch
import torch.distributed as dist

from tests.teacher.conftest import quick_config
from train.teacher.dist import close_dist, init_dist
from train.teacher.runner import TeacherTrainer


def main(data: str, out: str) -> None:
    d = init_dist()
    cfg = quick_config(data, out, eval_every=0, stage1_iters=2, stage2_iters=0)
    tr = TeacherTrainer(cfg, d)
    rows = [tr.iterate() for _ in range(2)]
    flat = torch.cat([p.detach().reshape(-1) for p in tr.policy.parameters()])
    norm = torch.cat([tr.policy.obs_norm.mean, tr.policy.obs_norm.var])
    obs = torch.as_tensor(tr.env.obs[:, -69:]).reshape(-1).contiguous()
    got = {k: [torch.empty_like(v) for _ in range(d.world)] for k, v in
           (("params", flat), ("norm", norm), ("obs", obs))}  # fmt: skip
    for k, v in (("params", flat), ("norm", norm), ("obs", obs)):
        dist.all_gather(got[k], v)
    if d.main:
        verdict = {
            "world": d.world,
            "params_equal": bool(torch.equal(got["params"][0], got["params"][1])),
            "norm_equal": bool(torch.equal(got["norm"][0], got["norm"][1])),
            "obs_differ": not torch.equal(got["obs"][0], got["obs"][1]),
            "params_moved": rows[-1]["ppo/grad_norm"] > 0,
            "env_steps": rows[-1]["perf/env_steps"],
        }
        Path(out, "dist.json").write_text(json.dumps(verdict))
    tr.close()
    close_dist(d)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
