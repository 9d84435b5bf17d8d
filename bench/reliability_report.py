"""Run the fault matrix, the fuzzers (bigger budget) and a long soak, and write the tables of
``docs/reliability.md`` from what they observed.

    python bench/reliability_report.py [--soak-minutes 30] [--fuzz-examples 5000] \
        [--out docs/reliability_results.md]

Every row comes from a test that asserts its outcome; the times are the ones the tests
measured. Prints the Markdown and writes it to ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _machine() -> str:
    cpu = "unknown cpu"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    py = platform.python_version()
    return f"{platform.machine()}, {os.cpu_count()} cores ({cpu}), Python {py}"


def _commit() -> str:
    r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return r.stdout.strip() or "unknown"


def _soak_table(soak: dict) -> list[str]:
    """Loop lateness per minute of the soak, and its memory at start and end."""
    out = [
        "",
        f"Soak: {soak['ticks']} ticks, {soak['missed_deadlines']} missed deadlines, RSS "
        f"{soak['rss_mb_start']} -> {soak['rss_mb_end']} MB ({soak['rss_growth_pct']:+.2f}% "
        f"after warm-up), prompts {soak['prompt_outcomes']}, faults {soak['faults'] or 'none'}.",
        "",
        "| minute | lateness p50 (ms) | p99 (ms) | max (ms) |",
        "|---|---|---|---|",
    ]
    for m in soak["jitter_per_minute"]:
        out.append(f"| {m['minute']} | {m['p50_ms']} | {m['p99_ms']} | {m['max_ms']} |")
    return out + _stall_lines(soak)


def _stall_lines(soak: dict) -> list[str]:
    """Each fault with whether the independent probe saw the machine stall, and the worst
    stalls of the daemon loop, its receive thread and the sim with their attribution."""
    late, late_m = soak.get("late_wakeups"), soak.get("late_wakeups_with_machine_stall")
    out = [
        "",
        f"Machine (independent probe): {soak.get('machine')}.",
        "",
        f"Loop wake-ups later than half a period (missed deadlines): {late}, of which {late_m} "
        "during a machine stall.",
        "",
    ]
    hits = soak.get("faults_with_machine_stall") or [None] * len(soak["faults"])
    for t, f, h in zip(soak.get("fault_times_s", []), soak["faults"], hits, strict=False):
        out.append(f"- fault at {t} s: {f} (machine stall at the same time: {h})")
    out += ["", "| thread | stalls | worst gap (ms) | on CPU (ms) | in run queue (ms) |",
            "|---|---|---|---|---|"]  # fmt: skip
    st = soak.get("stalls") or {}
    for name, rec in (("daemon loop", (st.get("daemon") or {}).get("loop")),
                      ("daemon LCM receive", (st.get("daemon") or {}).get("lcm_rx")),
                      ("sim 500 Hz loop", st.get("sim"))):  # fmt: skip
        if rec and rec["worst"]:
            w = rec["worst"][0]
            out.append(f"| {name} | {rec['count']} | {w['gap_ms']} | {w['cpu_ms']} | "
                       f"{w['runq_ms']} |")  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--soak-minutes", type=float, default=30.0)
    ap.add_argument("--fuzz-examples", type=int, default=5000)
    ap.add_argument(
        "--soak-rt-priority",
        type=int,
        default=None,
        help="Run the soak's daemon and sim at SCHED_FIFO with this priority (the robot's "
        "configuration; default: normal scheduling)",
    )
    ap.add_argument("--out", default="docs/reliability_results.md")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "faults.jsonl"
        env = {
            **os.environ,
            "RGD_FAULT_REPORT": str(report),
            "RGD_SOAK_MINUTES": str(a.soak_minutes),
            "RGD_FUZZ_EXAMPLES": str(a.fuzz_examples),
            "RGD_SOAK_JSON": str(Path(tmp) / "soak.json"),
            "RGD_SOAK_RT_PRIORITY": str(a.soak_rt_priority or ""),
        }
        t0 = time.monotonic()
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "tests/faults",
                "-m",
                "slow or not slow",
                "-p",
                "no:cacheprovider",
            ],
            env=env,
            capture_output=True,
            text=True,
        )
        wall = time.monotonic() - t0
        rows = [json.loads(x) for x in report.read_text().splitlines()] if report.exists() else []
        soak_path = Path(tmp) / "soak.json"
        soak = json.loads(soak_path.read_text()) if soak_path.exists() else None
    summary = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else "no output"
    lines = [
        f"Produced by `python bench/reliability_report.py --soak-minutes {a.soak_minutes:g} "
        f"--fuzz-examples {a.fuzz_examples}"
        + (f" --soak-rt-priority {a.soak_rt_priority}" if a.soak_rt_priority else "")
        + f"` at commit `{_commit()}` on {_machine()}, "
        f"{time.strftime('%Y-%m-%d')}; pytest: {summary} ({wall / 60:.1f} min).",
        "",
        "| case | observed outcome | time to outcome |",
        "|---|---|---|",
    ]
    for row in rows:
        t = (
            ""
            if row.get("seconds") is None
            else f"{row['seconds'] * 1e3:.0f} ms"
            if row["seconds"] < 10
            else f"{row['seconds']:.1f} s"
        )
        lines.append(f"| {row['case']} | {row['outcome']} | {t} |")
    if soak:
        lines += _soak_table(soak)
    text = "\n".join(lines) + "\n"
    print(text)
    if r.returncode != 0:
        print(r.stdout[-5000:], file=sys.stderr)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    sys.exit(r.returncode)


if __name__ == "__main__":
    main()
