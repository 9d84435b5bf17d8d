"""``rgd soak``: sim + daemon for M minutes with a prompt every few seconds; reports memory
growth, deadline misses, jitter percentiles over time, faults and prompt outcomes."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from pydantic import Field

from rgd.config import RgdConfig
from rgd.daemon.client import EVENT_NAMES
from rgd.daemon.harness import DaemonProcess
from rgd.daemon.ticklog import load_ticks, miss_tolerance_s
from rgd.daemon.tool_artifacts import DEFAULT_ARTIFACTS, resolve_tool_artifacts, stack_args
from rgd.machine_probe import FAULT_STALL_MS, MachineWitness
from rgd.protocol import DEFAULT_LCM_URL

PROMPTS = (
    "wave your right hand", "walk forward slowly", "raise both arms", "turn left in place",
    "squat down", "kick with your left leg", "bow", "march in place", "clap your hands",
    "look around", "punch forward with the right fist", "do jumping jacks",
)  # fmt: skip


class SoakConfig(RgdConfig):
    minutes: float = Field(2.0, gt=0.0, le=24 * 60, description="How long to run [min].")
    artifacts: str = Field(DEFAULT_ARTIFACTS, description="Artifact directory.")
    prompt_every_s: float = Field(4.0, gt=0.5, le=600.0, description="Prompt period [s].")
    prompt_duration_s: float = Field(3.0, gt=0.0, le=30.0, description="Motion length [s].")
    sample_every_s: float = Field(5.0, gt=0.5, description="Memory sampling period [s].")
    warmup_fraction: float = Field(
        0.2, ge=0.0, lt=1.0, description="Memory growth is measured after this part of the run."
    )
    gantry: bool | None = Field(
        None,
        description="Hang the robot on the sim's gantry (default: iff the student is untrained).",
    )
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (UDP multicast).")
    log_dir: str | None = Field(None, description="Keep the session here.")
    rt_priority: int | None = Field(
        None, ge=1, le=99, description="SCHED_FIFO priority for the daemon loop and the sim."
    )


def rss_mb(pid: int) -> float:
    """Resident set size of ``pid`` in MiB (0 if it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def descendants(pid: int) -> list[int]:
    """All live descendants of ``pid`` (the sim child, the generator worker)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        out += [int(k) for k in kids]
        todo += [int(k) for k in kids]
    return out


def run_soak(cfg: SoakConfig, echo=print) -> dict:
    artifacts, gantry = resolve_tool_artifacts(cfg.artifacts, cfg.gantry, echo)
    cfg = cfg.model_copy(update={"artifacts": artifacts, "gantry": gantry})
    with MachineWitness() as machine:
        rep = _soak(cfg, stack_args(gantry, cfg.rt_priority), echo)
    fault_mono, ticks = rep.pop("_fault_mono"), rep.pop("_ticks")  # internal, not reported
    return {**rep, **_attribute(fault_mono, ticks, machine)}


def _attribute(fault_mono: list[float], ticks: dict, machine: MachineWitness) -> dict:
    """Which faults and late wake-ups of the loop came with a stall of the independent probe
    (the machine's, not ours)."""
    witness = machine.result
    late = machine.late_wakeups(ticks["t"], ticks["late"], miss_tolerance_s(ticks))
    if witness is None:
        return {"machine": None, "faults_with_machine_stall": None, **late}
    gaps = witness["gaps"]
    worst = sorted(gaps, key=lambda g: -g[1])[:10]
    return {
        "machine": {
            "probe_scheduling": witness["scheduling"],
            "stalls_over_ms": witness["threshold_ms"],
            "stalls": len(gaps),
            f"stalls_over_{FAULT_STALL_MS:g}ms": sum(g[1] * 1e3 >= FAULT_STALL_MS for g in gaps),
            "worst_ms": [round(g[1] * 1e3, 1) for g in worst],
        },
        "faults_with_machine_stall": [bool(machine.stalls_near(t)) for t in fault_mono],
        **late,
    }


def _soak(cfg: SoakConfig, stack: dict[str, tuple[str, ...]], echo) -> dict:
    samples: list[tuple[float, float, float]] = []  # (t, daemon+worker MiB, total MiB)
    sent: list[str] = []
    faults: list[str] = []
    fault_at: list[float] = []
    fault_mono: list[float] = []
    resets = 0
    with DaemonProcess(cfg.artifacts, cfg.lcm_url, cfg.log_dir, **stack) as d:
        d.wait_state("IDLE", timeout=120.0)
        c = d.client
        t0 = time.monotonic()
        end = t0 + cfg.minutes * 60.0
        next_prompt, next_sample, next_echo, i = t0, t0, t0 + 60.0, 0
        last_fault = ""
        while (now := time.monotonic()) < end:
            if now >= next_prompt:
                sent.append(c.send_prompt(PROMPTS[i % len(PROMPTS)], cfg.prompt_duration_s))
                i += 1
                next_prompt += cfg.prompt_every_s
            if now >= next_sample:
                procs = [d.proc.pid, *descendants(d.proc.pid)]
                mem = [rss_mb(p) for p in procs]
                samples.append((now - t0, sum(mem[:1] + mem[2:]), sum(mem)))
                next_sample += cfg.sample_every_s
            c.spin(0.05)
            if c.statuses and c.statuses[-1].fault_reason != last_fault:
                last_fault = c.statuses[-1].fault_reason
                if last_fault:
                    faults.append(last_fault)
                    fault_at.append(round(now - t0, 1))
                    fault_mono.append(now)
                    echo(f"fault at {now - t0:.0f} s: {last_fault}; resetting")
                    c.control(2, lambda s: s.state != 4)
                    resets += 1
            if now >= next_echo:
                next_echo += 60.0
                echo(
                    f"{(now - t0) / 60:.1f} min: {len(sent)} prompts, {len(faults)} faults, "
                    f"RSS {samples[-1][2]:.0f} MiB"
                )
        c.spin(cfg.prompt_duration_s + 1.0)
        status = c.status()
        d.stop()
        ticks = load_ticks(d.log_dir / "ticks.npz")
        serve = d.summary()
        outcomes = [_outcome(c.prompt_events(pid)) for pid in sent]
        log_dir = str(d.log_dir)
        stalls = {"daemon": serve.get("stalls"), "sim": d.sim_summary().get("stalls")}
    rep = _report(cfg, samples, ticks, serve, status, faults, resets, outcomes, log_dir)
    return {**rep, "fault_times_s": fault_at, "stalls": stalls, "_fault_mono": fault_mono,
            "_ticks": {"t": ticks["t"], "late": ticks["late"]}}  # fmt: skip


def _outcome(events) -> str:
    kinds = [EVENT_NAMES.get(e.kind, "?") for e in events]
    for k in ("rejected", "finished", "preempted"):
        if k in kinds:
            return k
    return "no answer" if not kinds else kinds[-1]


def _report(cfg, samples, ticks, serve, status, faults, resets, outcomes, log_dir) -> dict:
    mem = np.array(samples) if samples else np.zeros((0, 3))
    warm = mem[mem[:, 0] >= cfg.warmup_fraction * cfg.minutes * 60.0] if len(mem) else mem
    growth = float((warm[-1, 2] - warm[0, 2]) / warm[0, 2] * 100.0) if len(warm) >= 2 else 0.0
    late = ticks["late"] * 1e3
    t = ticks["t"] - ticks["t"][0]
    per_min = []
    for m in range(int(np.ceil(t[-1] / 60.0)) if len(t) else 0):
        sel = late[(t >= m * 60) & (t < (m + 1) * 60)]
        if sel.size:
            per_min.append(
                {
                    "minute": m,
                    "p50_ms": round(float(np.percentile(sel, 50)), 4),
                    "p99_ms": round(float(np.percentile(sel, 99)), 4),
                    "max_ms": round(float(sel.max()), 4),
                }
            )
    counts = {k: outcomes.count(k) for k in sorted(set(outcomes))}
    return {
        "minutes": cfg.minutes,
        "artifacts": cfg.artifacts,
        "gantry": cfg.gantry,
        "missed_deadlines": int(serve["missed_deadlines"]),
        "ticks": int(serve["ticks"]),
        "rss_mb_start": round(float(warm[0, 2]), 1) if len(warm) else None,
        "rss_mb_end": round(float(mem[-1, 2]), 1) if len(mem) else None,
        "rss_growth_pct": round(growth, 2),
        "faults": faults,
        "resets": resets,
        "prompts_sent": len(outcomes),
        "prompts_ok": counts.get("finished", 0),
        "prompts_rejected": counts.get("rejected", 0),
        "prompt_outcomes": counts,
        "jitter_per_minute": per_min,
        "jitter_p99_ms": round(float(np.percentile(late, 99)), 4) if late.size else None,
        "final_state": status.state_name,
        "memory_samples": [[round(a, 1), round(b, 1), round(c, 1)] for a, b, c in samples],
        "session": log_dir,
    }
