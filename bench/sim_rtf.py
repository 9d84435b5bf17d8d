"""Benchmark ``rgd sim``: real-time factor unpaced, and state rate / period error paced.

    python bench/sim_rtf.py [--duration 10] [--json out.json]

Runs the real ``rgd sim`` process (physics, PD, 500 Hz LCM publishing) inside a private
network namespace. Goals (issue 2): rtf >= 10 on one core; paced 500 +/- 1 Hz, p99 period
error < 0.5 ms.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from rgd.netns import enter_private_netns


def run(*args: str) -> dict:
    cmd = [sys.executable, "-m", "rgd.cli", "sim", "--json", "--quiet", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--json", dest="json_out")
    a = ap.parse_args()
    enter_private_netns()
    unpaced = run("--unpaced", "--duration", str(a.duration))
    paced = run("--duration", str(a.duration))
    rows = [
        ("unpaced real-time factor", f"{unpaced['rtf']:.1f}x", ">= 10x"),
        ("unpaced state messages/s", f"{unpaced['state_rate_hz']:.0f}", ""),
        ("paced state rate", f"{paced['state_rate_hz']:.2f} Hz", "500 +/- 1 Hz"),
        ("paced period error p50", f"{paced['period_error_p50_ms']:.3f} ms", ""),
        ("paced period error p99", f"{paced['period_error_p99_ms']:.3f} ms", "< 0.5 ms"),
        ("paced late ticks", str(paced["late_ticks"]), ""),
    ]
    print(f"rgd sim benchmark, {a.duration:g} s simulated each")
    print(f"| {'figure':28s} | {'measured':>12s} | {'goal':14s} |")
    print(f"|{'-' * 30}|{'-' * 14}|{'-' * 16}|")
    for name, val, goal in rows:
        print(f"| {name:28s} | {val:>12s} | {goal:14s} |")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump({"unpaced": unpaced, "paced": paced}, f, indent=2)


if __name__ == "__main__":
    main()
