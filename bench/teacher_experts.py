"""Seconds per teacher training iteration against the number of actor experts, on one host.

    python bench/teacher_experts.py --data runs/data-quick-bal-cap [--experts 1 3 5 7]
        [--iters 20] [--rounds 2] [--json out.json]

Each measurement is the default preset under 2 torchrun ranks (how teacher runs are launched
on 2 cores) with the T24 recipe's physics overrides (5 ms, 200 Hz low-level PD). Fresh runs'
first iterations are slower than a trained run's, so the figures compare the counts with
each other, not with the T-runs' logs. Expert counts are interleaved round by round, so a
host that slows down part-way slows every count alike; the first iteration of each run is
dropped as warm-up. Prints the median seconds per iteration and env steps/s per count.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys

from rgd.machine_probe import cpu_times, steal_pct

sys.path.insert(0, os.path.dirname(__file__))
from env_throughput import torchrun_rates  # noqa: E402

RECIPE = ("env.sim.physics_dt=0.005", "env.sim.lowlevel_hz=200")  # torchrun_rates: eval_every=0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="rgd data build output")
    ap.add_argument("--experts", type=int, nargs="+", default=[1, 3, 5, 7])
    ap.add_argument("--iters", type=int, default=20, help="iterations measured per run")
    ap.add_argument("--rounds", type=int, default=2, help="runs per expert count")
    ap.add_argument("--json", dest="json_out")
    a = ap.parse_args()

    runs: dict[int, list[dict]] = {k: [] for k in a.experts}
    s0 = cpu_times()
    for r in range(a.rounds):
        for k in a.experts:
            res = torchrun_rates(a.data, 0, a.iters, (*RECIPE, f"net.num_experts={k}"))
            runs[k].append(res)
            print(f"round {r + 1}, {k} experts: {res['s_per_iter']:.3f} s/iteration", flush=True)
    steal = steal_pct(s0, cpu_times())
    out = {"iters": a.iters, "rounds": a.rounds, "recipe": RECIPE, "steal_pct": steal, "runs": {}}
    print(f"\n{'experts':>7} {'s/iteration':>12} {'iteration steps/s':>18} {'rollout steps/s':>16}")
    for k, rs in runs.items():
        row = {
            "s_per_iter": statistics.median(x["s_per_iter"] for x in rs),
            "iteration": statistics.median(x["iteration"] for x in rs),
            "rollout": statistics.median(x["rollout"] for x in rs),
            "each": rs,
        }
        out["runs"][k] = row
        s, it, ro = row["s_per_iter"], row["iteration"], row["rollout"]
        print(f"{k:>7} {s:>12.3f} {it:>18.0f} {ro:>16.0f}")
    if steal is not None:
        print(f"host steal during the runs: {steal:.1f} %")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
