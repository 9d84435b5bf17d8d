"""Student latency on one core: p50/p99 of ``StudentRunner.act_steps`` (the daemon's call,
numpy in and out) for DDIM steps 1, 2, 5 and 10, next to a plain TorchScript DDIM loop of the
same network that recomputes everything every step.

    python bench/student_latency.py                   # random default-size student
    python bench/student_latency.py --artifact DIR    # an exported artifact
"""

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policies.diffusion import ddim_timesteps, ddim_x0_coefficients  # noqa: E402
from policies.layers import count_parameters  # noqa: E402
from policies.student import DiffusionStudent  # noqa: E402


class PlainDDIM(nn.Module):
    """The unoptimized baseline: every step embeds the step and recomputes all modulations."""

    ts: list[int]
    cx: list[float]
    c0: list[float]

    def __init__(self, s: DiffusionStudent, steps: int):
        super().__init__()
        self.s = s
        ts = ddim_timesteps(s.train_timesteps, steps)
        cx, c0 = ddim_x0_coefficients(s.ac, ts)
        self.ts, self.cx, self.c0 = ts.tolist(), cx.tolist(), c0.tolist()

    def forward(self, history: Tensor, latent: Tensor, noise: Tensor) -> Tensor:
        x = noise
        for i in range(len(self.ts)):
            t = torch.full((1,), self.ts[i], dtype=torch.long)
            x0 = self.s(x, t, history, latent)
            x = self.cx[i] * x + self.c0[i] * x0
        return x


def rss_mb() -> float:
    """Resident set size of this process now [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def percentiles(fn, iters: int, warmup: int = 200) -> tuple[float, float, float]:
    for _ in range(warmup):
        fn()
    ts = np.empty(iters)
    for i in range(iters):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    ts *= 1e3
    return float(np.percentile(ts, 50)), float(np.percentile(ts, 99)), float(ts.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--artifact", type=Path, help="artifact directory (default: random)")
    ap.add_argument("--preset", default="default", help="sizes of the random student")
    ap.add_argument("--iters", type=int, default=5000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-baseline", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore", DeprecationWarning)
    torch.set_num_threads(args.threads)
    from policies.artifact import load_artifact
    from policies.export import export_artifact, random_modules

    student = None
    tmp = None
    art_dir = args.artifact
    if art_dir is None:
        student, gen, _ = random_modules(args.preset, seed=0)
        tmp = tempfile.TemporaryDirectory()
        art_dir = export_artifact(Path(tmp.name) / "a", student, gen, None, name="bench")
    rss0 = rss_mb()
    art = load_artifact(art_dir, load_generator=False)
    rss1 = rss_mb()
    m = art.manifest
    size = (Path(art_dir) / "student.ts").stat().st_size
    print(
        f"student: kind {m.student.kind}, {m.student.parameters:,} parameters, student.ts "
        f"{size / 1e6:.2f} MB, {args.threads} thread(s), torch {torch.__version__}, "
        f"load average {Path('/proc/loadavg').read_text().split()[0]}"
    )
    print(f"  config: {m.student.config}")
    print(f"  RSS +{rss1 - rss0:.1f} MB for loading it (process {rss1:.0f} MB)")
    rng = np.random.default_rng(0)
    h = rng.normal(size=750).astype(np.float32)
    z = rng.normal(size=m.student.condition_dim).astype(np.float32)
    print(
        f"\n{'DDIM steps':>10} {'p50 ms':>8} {'p99 ms':>8} {'mean ms':>8}"
        "   (StudentRunner.act_steps)"
    )
    for k in art.student.table_steps:
        p50, p99, mean = percentiles(lambda k=k: art.student.act_steps(h, z, None, k), args.iters)
        mark = "  <- manifest ddim_steps" if k == m.ddim_steps else ""
        print(f"{k:>10} {p50:>8.3f} {p99:>8.3f} {mean:>8.3f}{mark}")
    if student is not None and not args.no_baseline and isinstance(student, DiffusionStudent):
        plain = torch.jit.script(PlainDDIM(student.eval(), m.ddim_steps))
        ht, zt = torch.tensor(h)[None], torch.tensor(z)[None]
        nt = torch.zeros(1, 23)
        with torch.inference_mode():
            p50, p99, mean = percentiles(lambda: plain(ht, zt, nt), max(500, args.iters // 5))
        print(
            f"\nbaseline: plain TorchScript DDIM loop, {m.ddim_steps} steps "
            f"({count_parameters(student):,} parameters): p50 {p50:.3f} ms, p99 {p99:.3f} ms"
        )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
