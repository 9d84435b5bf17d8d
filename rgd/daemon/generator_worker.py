"""The generator worker: text -> latent tokens (or, with the explicit pipeline, -> decoded,
retargeted reference targets) in a separate process, off the control path.

The control loop never waits for it. Requests go down a queue; rows come back in chunks as
the pipeline (``rgd.daemon.pipeline``) finalizes them: latent tokens in temporal order as the
generator makes them, so a motion starts after its first chunk; the explicit pipeline's
reference rows in one chunk once decoding and retargeting are done. Every chunk carries the
stage timings so far (text encoding, generation, decoding, retargeting).
The newest request wins: older ones still waiting are skipped, and a generation in progress
is abandoned as soon as a newer request is queued.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import time
import traceback
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GenRequest:
    id: str
    text: str
    duration_s: float | None
    seed: int
    t_sent: float  # time.monotonic() in the parent (same clock in both processes)


def _worker_main(
    artifacts: str,
    idle: GenRequest,
    req_q: mp.Queue,
    out_q: mp.Queue,
    nice: int,
    pipeline: str = "latent",
    retarget: str = "fast",
    sched: str = "idle",
) -> None:
    from rgd.procutil import die_with_parent, set_idle_scheduling, set_normal_scheduling

    die_with_parent()
    set_normal_scheduling()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    # never take CPU from the control loop or the robot
    if sched != "idle" or set_idle_scheduling() != "SCHED_IDLE":
        with contextlib.suppress(OSError):
            os.nice(nice)
    import torch

    torch.set_num_threads(1)
    try:
        from policies.artifact import load_artifact
        from rgd.daemon.pipeline import PromptPipeline

        gen = PromptPipeline(load_artifact(artifacts), pipeline, retarget)
        t0 = time.monotonic()
        tokens, stages = gen.run(idle.text, idle.duration_s, idle.seed)
        ms = (time.monotonic() - t0) * 1e3
        out_q.put(("ready", idle.id, {"tokens": tokens, "ms": ms, "stages": stages}))
    except Exception as e:
        out_q.put(("fatal", "", {"error": f"{type(e).__name__}: {e}"}))
        return
    arrived: list = []
    while True:
        pending = arrived or [req_q.get()]
        pending += _drain(req_q)
        if any(r is None for r in pending):
            return
        *older, req = pending
        for o in older:
            out_q.put(("abandoned", o.id, {"reason": f"superseded by prompt {req.id}"}))
        arrived = _generate(gen, req, req_q, out_q)


def _drain(req_q: mp.Queue) -> list:
    items = []
    while True:
        try:
            items.append(req_q.get_nowait())
        except queue.Empty:
            return items


def _generate(gen, req: GenRequest, req_q: mp.Queue, out_q: mp.Queue) -> list:
    """Stream one request; returns requests that arrived meanwhile (which abandon it)."""
    n = 0
    first_ms = -1.0
    stages: dict[str, float] = {}
    try:
        for chunk, stages in gen.stream(req.text, req.duration_s, req.seed):
            chunk = np.asarray(chunk, dtype=np.float32)
            n += len(chunk)
            if first_ms < 0:
                first_ms = (time.monotonic() - req.t_sent) * 1e3
            info = {"tokens": chunk, "first_token_ms": first_ms, "stages": stages}
            out_q.put(("chunk", req.id, info))
            arrived = _drain(req_q)
            if arrived:
                newest = next((r.id for r in reversed(arrived) if r is not None), "")
                out_q.put(("abandoned", req.id, {"reason": f"superseded by prompt {newest}"}))
                return arrived
    except Exception as e:
        out_q.put(
            (
                "abandoned",
                req.id,
                {"reason": f"generation failed: {e}", "traceback": traceback.format_exc()},
            )
        )
        return []
    full_ms = (time.monotonic() - req.t_sent) * 1e3
    out_q.put(
        (
            "done",
            req.id,
            {"n_tokens": n, "full_latent_ms": full_ms, "first_token_ms": first_ms,
             "stages": stages},
        )
    )  # fmt: skip
    return []


THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _one_thread_env():
    """The worker's numerical libraries on one thread each: the explicit pipeline's
    retargeting (numpy, mink) would otherwise spread over every core and take CPU from the
    control loop and the robot."""
    old = {k: os.environ.get(k) for k in THREAD_VARS}
    os.environ.update(dict.fromkeys(THREAD_VARS, "1"))
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class GeneratorWorker:
    """Parent-side handle of the worker process."""

    def __init__(
        self,
        artifacts: str,
        idle: GenRequest,
        nice: int = 10,
        pipeline: str = "latent",
        retarget: str = "fast",
        sched: str = "idle",
    ):
        """Starts the process; it loads the artifact, runs the idle prompt through the
        pipeline once (reported as "ready" with its rows) and then serves requests."""
        ctx = mp.get_context("spawn")
        self.req_q: mp.Queue = ctx.Queue()
        self.out_q: mp.Queue = ctx.Queue()
        self.proc = ctx.Process(
            target=_worker_main,
            args=(artifacts, idle, self.req_q, self.out_q, nice, pipeline, retarget, sched),
            name="rgd-generator",
            daemon=True,
        )
        with _one_thread_env():  # read by the child's BLAS/OpenMP at import
            self.proc.start()
        self.ready = False
        self.busy: set[str] = set()

    def request(self, req: GenRequest) -> None:
        self.busy.add(req.id)
        self.req_q.put(req)

    def poll(self, max_items: int = 32) -> list[tuple[str, str, dict]]:
        """Results that arrived since the last call (non-blocking)."""
        out = []
        for _ in range(max_items):
            try:
                kind, rid, info = self.out_q.get_nowait()
            except queue.Empty:
                break
            if kind == "ready":
                self.ready = True
            if kind in ("done", "abandoned"):
                self.busy.discard(rid)
            out.append((kind, rid, info))
        return out

    @property
    def generating(self) -> bool:
        return bool(self.busy)

    def close(self, timeout: float = 3.0) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.req_q.put(None)
        self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(1.0)
