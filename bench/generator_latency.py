"""Generator latency on 2 cores: prompt -> first latent token, and -> 20 tokens (4 s of
motion), through ``GeneratorRunner.stream`` (text encoding included, cache cleared), p50/p99.

    python bench/generator_latency.py                   # random default-size artifact
    python bench/generator_latency.py --artifact DIR    # an exported artifact
"""

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

PROMPTS = [
    "a person walks forward slowly",
    "someone waves with the right hand",
    "a man jumps up twice",
    "the person turns around and sits down",
    "a person kicks with the left leg",
    "somebody raises both arms above the head",
]


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def pct(xs: list[float]) -> str:
    a = np.array(xs) * 1e3
    return f"p50 {np.percentile(a, 50):7.1f} ms  p99 {np.percentile(a, 99):7.1f} ms  (n={len(a)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--artifact", type=Path, help="artifact directory (default: random)")
    ap.add_argument("--preset", default="default", help="sizes of the random generator")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tokens", type=int, default=20)
    args = ap.parse_args()
    warnings.simplefilter("ignore", DeprecationWarning)
    torch.set_num_threads(args.threads)
    from policies.artifact import load_artifact
    from policies.export import export_random
    from policies.observation import TOKEN_HZ

    tmp = None
    art_dir = args.artifact
    if art_dir is None:
        tmp = tempfile.TemporaryDirectory()
        art_dir = export_random(Path(tmp.name) / "a", preset=args.preset)
    rss0 = rss_mb()
    t0 = time.perf_counter()
    art = load_artifact(art_dir)
    load_s = time.perf_counter() - t0
    rss1 = rss_mb()
    g, m = art.generator, art.manifest.generator
    size = (Path(art_dir) / "generator.ts").stat().st_size
    print(
        f"generator: {m.parameters:,} parameters, generator.ts {size / 1e6:.1f} MB, "
        f"{m.objective}/{m.sampler} {m.sampling_steps} steps, cfg {m.cfg_scale}, chunks "
        f"{m.first_chunk_tokens}+{m.chunk_tokens}, {args.threads} threads, load average "
        f"{Path('/proc/loadavg').read_text().split()[0]}"
    )
    print(
        f"  load_artifact (checks, text encoder, warm-up) {load_s:.1f} s, "
        f"RSS +{rss1 - rss0:.0f} MB (process {rss1:.0f} MB)"
    )
    duration = args.tokens / TOKEN_HZ
    first, total, first_cached, encode = [], [], [], []
    for _ in range(args.repeats):
        for text in PROMPTS:
            g.encoder.clear_cache()
            t = time.perf_counter()
            g.encoder.encode(text)
            encode.append(time.perf_counter() - t)
            g.encoder.clear_cache()
            t = time.perf_counter()
            it = g.stream(text, duration, seed=0)
            chunk = next(it)
            first.append(time.perf_counter() - t)
            n = len(chunk) + sum(len(c) for c in it)
            total.append(time.perf_counter() - t)
            assert n == args.tokens
            t = time.perf_counter()
            next(g.stream(text, duration, seed=1))
            first_cached.append(time.perf_counter() - t)
    print(f"\ntext encoding alone            {pct(encode)}")
    print(f"first token (text encoded)     {pct(first)}")
    print(f"first token (text cached)      {pct(first_cached)}")
    print(f"{args.tokens} tokens, streamed          {pct(total)}")
    it_t = []
    for text in PROMPTS:
        t = time.perf_counter()
        g.generate(text, duration, seed=0, order="iterative")
        it_t.append(time.perf_counter() - t)
    print(f"{args.tokens} tokens, iterative order   {pct(it_t)}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
