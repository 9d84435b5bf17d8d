"""The training loop every language trainer shares.

A ``Task`` supplies the module, its rank's shard of global batch ``step`` and the loss; the
loop does the rest: AdamW with warm-up and decay, gradient clipping, an EMA of the weights,
TensorBoard and JSONL logs with throughput, periodic validation, checkpoints every N steps
and on SIGTERM, exact resume, and a stop on a non-finite loss that leaves the last good
checkpoint alone. Under torchrun the module is wrapped in DDP and only rank 0 writes.
"""

from __future__ import annotations

import copy
import json
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import torch
from torch import Tensor, nn

from train.language.checkpoint import (
    atomic_json,
    check_resumable,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from train.language.config import TrainCommon
from train.language.dist import DistInfo, all_mean, any_rank, barrier, wrap

Progress = Callable[[int, int, dict], None]
Hook = Callable[[int, nn.Module], None]
LOG_FILE, SUMMARY_FILE, CONFIG_FILE = "train_log.jsonl", "summary.json", "config.json"


class TrainingStopped(RuntimeError):
    """Training stopped on a non-finite loss or gradient; names the step and the checkpoint."""


class Task(Protocol):
    kind: str
    model: nn.Module

    def batch(self, step: int) -> Any: ...

    def loss(self, model: nn.Module, batch: Any, gen: torch.Generator) -> dict[str, Tensor]: ...

    def samples(self, batch: Any) -> int: ...

    def validate(self, model: nn.Module) -> dict[str, float]: ...

    def write_model(self, model: nn.Module, run_dir: Path, step: int, complete: bool) -> None: ...


class _LossModule(nn.Module):
    """What DDP wraps: ``forward`` is the task's loss, so gradients sync in backward."""

    def __init__(self, task: Task, model: nn.Module):
        super().__init__()
        self.model = model
        self._task = [task]  # a list keeps the task out of the module tree

    def forward(self, batch: Any, gen: torch.Generator) -> dict[str, Tensor]:
        return self._task[0].loss(self.model, batch, gen)


@dataclass
class LoopResult:
    status: str  # "done" or "interrupted"
    step: int
    last: dict[str, float] = field(default_factory=dict)
    val: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0


def lr_at(step: int, cfg: TrainCommon) -> float:
    """Learning rate of 1-based ``step``: linear warm-up, then the configured decay."""
    if cfg.warmup_steps and step <= cfg.warmup_steps:
        return cfg.lr * step / cfg.warmup_steps
    if cfg.lr_schedule == "constant":
        return cfg.lr
    if cfg.lr_schedule == "step":
        return cfg.lr * cfg.lr_decay ** sum(step > m for m in cfg.lr_milestones)
    span = max(1, cfg.steps - cfg.warmup_steps)
    t = min(1.0, (step - cfg.warmup_steps) / span)
    lo = cfg.lr * cfg.lr_min_ratio
    return lo + 0.5 * (cfg.lr - lo) * (1.0 + math.cos(math.pi * t))


def make_optimizer(model: nn.Module, cfg: TrainCommon) -> torch.optim.Optimizer:
    """AdamW; matrices decay, biases / norms / embeddings-as-vectors do not."""
    decay = [p for p in model.parameters() if p.requires_grad and p.ndim >= 2]
    rest = [p for p in model.parameters() if p.requires_grad and p.ndim < 2]
    groups = [{"params": decay, "weight_decay": cfg.weight_decay}]
    if rest:
        groups.append({"params": rest, "weight_decay": 0.0})
    return torch.optim.AdamW(groups, lr=cfg.lr, betas=cfg.betas)


@torch.no_grad()
def ema_update(ema: nn.Module, model: nn.Module, decay: float, step: int) -> None:
    """EMA with the usual warm-up ``min(decay, (1 + step) / (10 + step))``."""
    d = min(decay, (1.0 + step) / (10.0 + step))
    for e, p in zip(ema.parameters(), model.parameters(), strict=True):
        e.mul_(d).add_(p.detach(), alpha=1.0 - d)
    for e, b in zip(ema.buffers(), model.buffers(), strict=True):
        e.copy_(b)


def step_seed(cfg: TrainCommon, step: int, rank: int) -> int:
    return (cfg.seed * 1_000_003 + step) * 1009 + rank


class _Logger:
    """JSONL rows and TensorBoard scalars, rank 0 only."""

    def __init__(self, run_dir: Path, info: DistInfo):
        self.on = info.main
        self.path = run_dir / LOG_FILE
        self.tb = None
        if self.on:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(run_dir / "tb"))

    def row(self, step: int, values: dict[str, float]) -> None:
        if not self.on:
            return
        with self.path.open("a") as fh:
            fh.write(json.dumps({"step": step, **values}) + "\n")
        for k, v in values.items():
            if isinstance(v, int | float) and math.isfinite(v):
                self.tb.add_scalar(k, v, step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


class _Stopper:
    """Turns SIGTERM into a flag the loop checks between steps (main thread only)."""

    def __init__(self) -> None:
        self.flag = False
        self.prev = None

    def __enter__(self) -> _Stopper:
        try:
            self.prev = signal.signal(signal.SIGTERM, self._handle)
        except ValueError:  # not the main thread: no handler, no graceful stop
            self.prev = None
        return self

    def _handle(self, *_: object) -> None:
        self.flag = True

    def __exit__(self, *exc) -> None:
        if self.prev is not None:
            signal.signal(signal.SIGTERM, self.prev)


class Trainer:
    """One run of a task: owns optimizer, EMA, checkpoints and logs."""

    def __init__(self, task: Task, cfg: TrainCommon, run_dir: Path, info: DistInfo):
        self.task, self.cfg, self.run_dir, self.info = task, cfg, run_dir, info
        self.model = task.model.to(info.device)
        self.opt = make_optimizer(self.model, cfg)
        self.ema = copy.deepcopy(self.model).eval() if cfg.ema_decay > 0 else None
        if self.ema is not None:
            self.ema.requires_grad_(False)
        self.step = 0
        self.last_ckpt: Path | None = None
        self.net = wrap(_LossModule(task, self.model), info)

    # ---- state ---------------------------------------------------------------------------

    def state(self) -> dict:
        return {
            "kind": self.task.kind,
            "step": self.step,
            "config": self.cfg.model_dump(mode="json"),
            "model": self.model.state_dict(),
            "optimizer": self.opt.state_dict(),
            "ema": self.ema.state_dict() if self.ema is not None else None,
        }

    def resume(self) -> bool:
        """Load the newest checkpoint (refusing one of another config); False if none."""
        p = latest_checkpoint(self.run_dir)
        if p is None:
            return False
        st = load_checkpoint(p, self.info.device)
        check_resumable(p, st["config"], self.cfg.model_dump(mode="json"))
        self.model.load_state_dict(st["model"])
        self.opt.load_state_dict(st["optimizer"])
        if self.ema is not None and st.get("ema") is not None:
            self.ema.load_state_dict(st["ema"])
        self.step, self.last_ckpt = int(st["step"]), p
        return True

    def start(self, resume: bool) -> bool:
        """Resume (if asked and possible) or refuse to overwrite a run; save the config.

        Returns whether a checkpoint was loaded.
        """
        resumed = self.resume() if resume else False
        if not resume and latest_checkpoint(self.run_dir) is not None:
            raise FileExistsError(
                f"{self.run_dir}: already holds checkpoints; pass --resume to continue it, "
                "or choose another --out"
            )
        if self.info.main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            if not resumed:
                (self.run_dir / LOG_FILE).unlink(missing_ok=True)
            self.cfg.save(self.run_dir / CONFIG_FILE)
        barrier(self.info)
        return resumed

    def note(self, values: dict[str, float]) -> None:
        """A row in the training log outside the step rows (e.g. cache throughputs)."""
        if self.info.main and values:
            with (self.run_dir / LOG_FILE).open("a") as fh:
                fh.write(json.dumps({"step": self.step, **values}) + "\n")

    def eval_model(self) -> nn.Module:
        return self.ema if self.ema is not None else self.model

    def checkpoint(self) -> None:
        if self.info.main:
            self.last_ckpt = save_checkpoint(
                self.run_dir, self.step, self.state(), self.cfg.keep_checkpoints
            )
            m = self.eval_model()
            was = m.training
            m.eval()
            self.task.write_model(m, self.run_dir, self.step, self.step >= self.cfg.steps)
            m.train(was)
        barrier(self.info)

    # ---- one step ------------------------------------------------------------------------

    def _one_step(self) -> tuple[dict[str, float], int, bool]:
        cfg, info = self.cfg, self.info
        for g in self.opt.param_groups:
            g["lr"] = lr_at(self.step + 1, cfg)
        seed = step_seed(cfg, self.step + 1, info.rank)
        torch.manual_seed(seed)
        gen = torch.Generator(device=info.device).manual_seed(seed)
        batch = self.task.batch(self.step + 1)
        out = self.net(batch, gen)
        loss = out["loss"]
        self.opt.zero_grad(set_to_none=True)
        gnorm = float("nan")
        bad = any_rank(not bool(torch.isfinite(loss.detach())), info)
        if not bad:
            loss.backward()
            clip = cfg.grad_clip if cfg.grad_clip > 0 else float("inf")
            gnorm = float(torch.nn.utils.clip_grad_norm_(self.model.parameters(), clip))
            bad = any_rank(not math.isfinite(gnorm), info)
            if not bad:
                self.opt.step()
        vals = {f"train/{k}": float(v.detach()) for k, v in out.items()}
        vals["train/grad_norm"] = gnorm
        return vals, self.task.samples(batch), bad

    def _stopped(self, vals: dict[str, float]) -> TrainingStopped:
        where = (
            f"the last good checkpoint is {self.last_ckpt}"
            if self.last_ckpt is not None
            else "no checkpoint was written yet"
        )
        loss = vals.get("train/loss", float("nan"))
        return TrainingStopped(
            f"{self.task.kind}: non-finite loss or gradient (loss {loss}) at step "
            f"{self.step + 1}; training stopped, {where}"
        )

    # ---- the loop ------------------------------------------------------------------------

    def run(self, progress: Progress | None = None, hooks: list[Hook] | None = None) -> LoopResult:
        cfg, info = self.cfg, self.info
        if self.step >= cfg.steps:  # resumed a finished run: nothing to do, keep its summary
            return self._finished()
        log = _Logger(self.run_dir, info)
        res = LoopResult("done", self.step)
        acc: dict[str, float] = {}
        n_acc, samples, t_win, t0 = 0, 0, time.perf_counter(), time.perf_counter()
        self.model.train()
        try:
            with _Stopper() as stop:
                while self.step < cfg.steps:
                    vals, n, bad = self._one_step()
                    if bad:
                        raise self._stopped(vals)
                    self.step += 1
                    if self.ema is not None:
                        ema_update(self.ema, self.model, cfg.ema_decay, self.step)
                    for h in hooks or ():
                        h(self.step, self.model)
                    for k, v in vals.items():
                        acc[k] = acc.get(k, 0.0) + v
                    n_acc, samples = n_acc + 1, samples + n
                    end = self.step >= cfg.steps
                    if self.step % cfg.log_every == 0 or end:
                        dt = max(time.perf_counter() - t_win, 1e-9)
                        row = all_mean({k: v / n_acc for k, v in acc.items()}, info)
                        row["perf/train_samples_per_s"] = samples * info.world / dt
                        row["train/lr"] = self.opt.param_groups[0]["lr"]
                        res.last = row
                        log.row(self.step, row)
                        if progress is not None and info.main:
                            progress(self.step, cfg.steps, row)
                        acc, n_acc, samples, t_win = {}, 0, 0, time.perf_counter()
                    if cfg.val_every and (self.step % cfg.val_every == 0 or end):
                        t_val = time.perf_counter()
                        res.val = self._validate(log)
                        t_win += time.perf_counter() - t_val  # not training time
                    halt = any_rank(stop.flag, info)
                    if self.step % cfg.checkpoint_every == 0 or end or halt:
                        self.checkpoint()
                    if halt:
                        res.status = "interrupted"
                        break
        finally:
            log.close()
        res.step, res.seconds = self.step, time.perf_counter() - t0
        if info.main:
            atomic_json(
                {"status": res.status, "step": res.step, "last": res.last, "val": res.val,
                 "seconds_this_session": round(res.seconds, 2),
                 "checkpoint": str(self.last_ckpt) if self.last_ckpt else None},
                self.run_dir / SUMMARY_FILE,
            )  # fmt: skip
        return res

    def _finished(self) -> LoopResult:
        p = self.run_dir / SUMMARY_FILE
        old = json.loads(p.read_text()) if p.is_file() else {}
        return LoopResult("done", self.step, old.get("last", {}), old.get("val", {}), 0.0)

    def _validate(self, log: _Logger) -> dict[str, float]:
        out: dict[str, float] = {}
        if self.info.main:
            m = self.eval_model()
            was = m.training
            m.eval()
            t = time.perf_counter()
            with torch.no_grad():
                out = self.task.validate(m)
            out["perf/val_seconds"] = time.perf_counter() - t
            m.train(was)
            log.row(self.step, out)
        barrier(self.info)
        return out
