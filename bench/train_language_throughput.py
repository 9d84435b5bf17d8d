"""Throughput of the language trainers' steps and of batched generation (samples/s).

    python bench/train_language_throughput.py --data runs/data_default --preset default

Builds each trainer's task on the data (the generator on a freshly initialized AE, so no
trained run is needed), times ``--steps`` optimizer steps after a warm-up step, and times
batched generation. Prints one JSON line per measurement.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch


def _time_steps(trainer, steps: int) -> float:
    trainer.model.train()
    trainer._one_step()
    trainer.step += 1
    t = time.perf_counter()
    n = 0
    for _ in range(steps):
        _, k, _ = trainer._one_step()
        trainer.step += 1
        n += k
    return n / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="runs/data_default")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)

    from rgd.config import preset
    from train.language.autoencoder import AutoencoderTask
    from train.language.data import load_data, resolve_data_dir
    from train.language.dist import DistInfo
    from train.language.evaluator import EvaluatorTask
    from train.language.generator import GeneratorTask
    from train.language.loop import Trainer
    from train.language.sampling import generate_batch

    info = DistInfo()
    data = load_data(resolve_data_dir(a.data))
    tmp = Path(tempfile.mkdtemp())
    over = {"data": str(data.root), "threads": a.threads}
    ae_cfg = preset("train.autoencoder", a.preset, out=str(tmp / "ae"), **over)
    ae_task = AutoencoderTask(ae_cfg, data, info)
    tr = Trainer(ae_task, ae_cfg, tmp / "ae", info)
    print(json.dumps({"step": "autoencoder", "samples_per_s": _time_steps(tr, a.steps)}))
    tr.checkpoint()  # writes model.pt for the generator task
    gen_cfg = preset("train.generator", a.preset, out=str(tmp / "gen"),
                     autoencoder=str(tmp / "ae"), **over)  # fmt: skip
    gen_task = GeneratorTask(gen_cfg, data, info)
    tr = Trainer(gen_task, gen_cfg, tmp / "gen", info)
    print(json.dumps({"step": "generator", "samples_per_s": _time_steps(tr, a.steps)}))
    gen = gen_task.model.eval()
    b, n = 64, gen.max_tokens
    t = time.perf_counter()
    generate_batch(gen, torch.randn(b, 384), torch.full((b,), n), torch.randn(b, n, 64))
    print(
        json.dumps(
            {"step": f"generate ({n} tokens)", "samples_per_s": b / (time.perf_counter() - t)}
        )
    )
    ev_cfg = preset("train.evaluator", a.preset, out=str(tmp / "ev"), **over)
    tr = Trainer(EvaluatorTask(ev_cfg, data, info), ev_cfg, tmp / "ev", info)
    print(json.dumps({"step": "evaluator", "samples_per_s": _time_steps(tr, a.steps)}))


if __name__ == "__main__":
    main()
