"""The generator worker generates each request at its own seed: a prompt repeated with its
seed repeats its motion (``rgd prompt --seed``), another seed gives another one."""

from __future__ import annotations

import time

import numpy as np

from policies.artifact import load_artifact
from rgd.daemon.generator_worker import GeneratorWorker, GenRequest


def _tokens(w: GeneratorWorker, rid: str, seed: int) -> np.ndarray:
    w.request(GenRequest(rid, "wave your right hand", 1.0, seed, time.monotonic()))
    chunks, end = [], time.monotonic() + 60
    while time.monotonic() < end:
        for kind, r, info in w.poll():
            assert kind != "abandoned" or r != rid, info
            if r == rid and kind == "chunk":
                chunks.append(info["tokens"])
            if r == rid and kind == "done":
                return np.concatenate(chunks)
        time.sleep(0.01)
    raise TimeoutError(rid)


def test_worker_generates_at_the_requests_seed(random_artifacts):
    idle = GenRequest("__idle__", "stand still", 1.0, 0, time.monotonic())
    w = GeneratorWorker(random_artifacts, idle, sched="normal")
    try:
        a, a2, b = _tokens(w, "a", 3), _tokens(w, "a2", 3), _tokens(w, "b", 4)
    finally:
        w.close()
    np.testing.assert_array_equal(a, a2)
    assert not np.allclose(a, b)
    gen = load_artifact(random_artifacts).generator  # what in-process evaluation generates
    np.testing.assert_allclose(a, gen.generate("wave your right hand", 1.0, 3), atol=1e-6)
