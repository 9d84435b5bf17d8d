"""``rgd latency``: the profiling tool a user runs on their own machine (or Jetson).

Measures, on this machine: student inference per tick for DDIM steps 1/2/5/10 (one thread);
then with a real ``rgd serve --sim`` session: LCM one-way latency, loop period jitter and
missed deadlines while idle and while a prompt is being generated, prompt -> first action,
prompt -> full latent, and lowstate -> command applied (including the injected latency). The
daemon runs with ``--idle-control policy`` so that the student is in the loop when idle too.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from pydantic import Field

from rgd.config import RgdConfig
from rgd.daemon.harness import DaemonProcess, wait_prompt_end
from rgd.daemon.replay import read_log, state_to_applied_ms
from rgd.daemon.ticklog import load_ticks, miss_tolerance_s
from rgd.daemon.tool_artifacts import DEFAULT_ARTIFACTS, resolve_tool_artifacts, stack_args
from rgd.machine_probe import MachineWitness
from rgd.protocol import DEFAULT_LCM_URL, LOWSTATE

PROMPTS = (
    "wave your right hand",
    "walk forward",
    "raise both arms",
    "turn left in place",
    "squat down and stand up",
    "kick with the left leg",
)


class LatencyConfig(RgdConfig):
    artifacts: str = Field(DEFAULT_ARTIFACTS, description="Artifact directory.")
    duration_s: float = Field(
        20.0, ge=4.0, le=3600.0, description="Measuring time with the daemon, half idle [s]."
    )
    student_iters: int = Field(2000, ge=50, description="Student calls per DDIM setting.")
    student_cold_iters: int = Field(
        250,
        ge=10,
        description="Student calls one control period apart (caches and CPU gone cold).",
    )
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (UDP multicast).")
    log_dir: str | None = Field(None, description="Keep the session here.")
    gantry: bool | None = Field(
        None,
        description="Hang the robot on the sim's gantry (default: iff the student is untrained).",
    )
    rt_priority: int | None = Field(
        None, ge=1, le=99, description="SCHED_FIFO priority for the daemon loop and the sim."
    )


def pct(a, qs=(50, 99)) -> dict:
    a = np.asarray(a, dtype=np.float64)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"n": 0}
    out = {f"p{q}": round(float(np.percentile(a, q)), 4) for q in qs}
    out.update(max=round(float(a.max()), 4), n=int(a.size))
    return out


def bench_student(
    artifacts: str, iters: int, cold_iters: int = 250
) -> tuple[dict[int, dict], dict, int]:
    """(per DDIM step count, calls back to back; the default step count once per control
    period, sleeping between calls as the loop does, which shows what caches and CPU idle
    states cost on this machine; that default step count)."""
    import torch

    from policies.artifact import load_artifact

    torch.set_num_threads(1)
    art = load_artifact(artifacts)
    st = art.student
    rng = np.random.default_rng(0)
    h = rng.normal(0, 0.3, st.history_dim).astype(np.float32)
    z = rng.normal(0, 1, st.cond_dim).astype(np.float32)
    n = np.zeros(st.action_dim, np.float32)

    def timed(steps: int, count: int, pause: float = 0.0) -> dict:
        ts = np.empty(count)
        for i in range(count):
            if pause:
                time.sleep(pause)
            t0 = time.perf_counter()
            st.act_steps(h, z, n, steps)
            ts[i] = time.perf_counter() - t0
        return pct(ts * 1e3)

    out: dict[int, dict] = {}
    for steps in (1, 2, 5, 10):
        timed(steps, 20)
        out[steps] = timed(steps, iters)
    default_steps = int(art.manifest.ddim_steps)
    return out, timed(default_steps, cold_iters, 1.0 / art.manifest.control_hz), default_steps


def run_latency(cfg: LatencyConfig, echo=print) -> dict:
    artifacts, gantry = resolve_tool_artifacts(cfg.artifacts, cfg.gantry, echo)
    echo("student inference (1 thread) ...")
    student, cold, default_steps = bench_student(
        artifacts, cfg.student_iters, cfg.student_cold_iters
    )
    echo("starting rgd serve --sim ...")
    prompts = []
    stack = stack_args(gantry, cfg.rt_priority)
    stack["extra"] += ("--idle-control", "policy")  # the student in the loop in the idle phase
    with (
        MachineWitness() as machine,
        DaemonProcess(artifacts, cfg.lcm_url, cfg.log_dir, **stack) as d,
    ):
        d.wait_state("IDLE", timeout=120.0)
        t_idle0 = time.monotonic()
        echo(f"idle phase {cfg.duration_s / 2:.0f} s ...")
        d.client.spin(cfg.duration_s / 2)
        t_gen0 = time.monotonic()
        echo(f"prompt phase {cfg.duration_s / 2:.0f} s ...")
        i = 0
        while time.monotonic() - t_gen0 < cfg.duration_s / 2:
            pid = d.client.send_prompt(PROMPTS[i % len(PROMPTS)], 2.0)
            prompts.append(wait_prompt_end(d.client, pid, 30.0))
            i += 1
        d.stop()
        ticks = load_ticks(d.log_dir / "ticks.npz")
        serve = d.summary()
        sim = d.sim_summary()
        session = read_log(d.log_file())
        log_dir = str(d.log_dir)
    del t_idle0
    rep = _report(cfg, student, default_steps, ticks, serve, sim, session, prompts, log_dir)
    late = machine.late_wakeups(ticks["t"], ticks["late"], miss_tolerance_s(ticks))
    extra = {"student_cold_ms": cold, "artifacts": artifacts, "gantry": gantry, **late}
    return {**rep, **extra, "rt_priority": cfg.rt_priority}


def _report(cfg, student, default_steps, ticks, serve, sim, session, prompts, log_dir) -> dict:
    late_ms = ticks["late"] * 1e3
    running = ticks["mode"] >= 2  # IDLE or EXECUTE: the student is in the loop
    gen = ticks["generating"] > 0
    states = session.of(LOWSTATE)
    stamps = np.array(session.stamps.get(LOWSTATE, []), dtype=np.float64)
    one_way = (stamps - np.array([m.utime for m in states], dtype=np.float64)) / 1e3
    started = [e for evs in prompts for e in evs if e.kind == 2]
    ended = [e for evs in prompts for e in evs if e.kind in (3, 4)]
    s2a = state_to_applied_ms(session)
    out = {
        "machine": _machine(),
        "student_ms": {str(k): v for k, v in student.items()},
        "student_default_steps": default_steps,
        "student_p99_ms": student[default_steps]["p99"]
        if default_steps in student
        else student[10]["p99"],
        "lcm_one_way_ms": pct(one_way),
        "loop_jitter_ms": {
            "all": pct(late_ms),
            "idle": pct(late_ms[running & ~gen]),
            "generating": pct(late_ms[running & gen]),
        },
        "loop_jitter_p99_ms": pct(late_ms[running]).get("p99"),
        "missed_deadlines": int(serve["missed_deadlines"]),
        "inference_in_loop_ms": pct(ticks["infer"][running] * 1e3),
        "prompts": len(prompts),
        "prompt_to_first_action_ms": pct([e.since_prompt_ms for e in started]).get("p50"),
        "prompt_to_first_action": pct([e.since_prompt_ms for e in started]),
        "prompt_to_full_latent": pct([e.full_latent_ms for e in ended if e.full_latent_ms > 0]),
        "first_token": pct([e.first_token_ms for e in ended if e.first_token_ms > 0]),
        "state_to_applied": pct(s2a),
        "state_to_applied_ms_p50": pct(s2a).get("p50"),
        "sim_injected_delay_ms": sim.get("injected_delay_ms"),
        "session": log_dir,
    }
    return out


def _machine() -> str:
    import os
    import platform

    return f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus".strip()


def format_table(r: dict) -> str:
    def row(name, d):
        if not d or not d.get("n"):
            return f"| {name:44s} | {'-':>8s} | {'-':>8s} | {'-':>8s} | {0:>6d} |"
        return (
            f"| {name:44s} | {d['p50']:8.3f} | {d['p99']:8.3f} | {d['max']:8.3f} | {d['n']:>6d} |"
        )

    lines = [
        f"rgd latency on {r['machine']} (ms), artifacts {r['artifacts']}"
        + (" (robot on the gantry)" if r["gantry"] else "")
        + (f", SCHED_FIFO {r['rt_priority']}" if r.get("rt_priority") else ""),
        f"| {'measurement':44s} | {'p50':>8s} | {'p99':>8s} | {'max':>8s} | {'n':>6s} |",
        f"|{'-' * 46}|{'-' * 10}|{'-' * 10}|{'-' * 10}|{'-' * 8}|",
    ]
    for k, v in r["student_ms"].items():
        mark = " (default)" if int(k) == r["student_default_steps"] else ""
        lines.append(row(f"student inference, DDIM {k} steps{mark}", v))
    if r.get("student_cold_ms"):
        lines.append(row("student inference, once per period (cold)", r["student_cold_ms"]))
    lines += [
        row("LCM one-way (lowstate publish -> daemon)", r["lcm_one_way_ms"]),
        row("loop period jitter, idle", r["loop_jitter_ms"]["idle"]),
        row("loop period jitter, while generating", r["loop_jitter_ms"]["generating"]),
        row("student inference inside the loop", r["inference_in_loop_ms"]),
        row("generator first token", r["first_token"]),
        row("prompt -> first action", r["prompt_to_first_action"]),
        row("prompt -> full latent", r["prompt_to_full_latent"]),
        row("lowstate -> command applied (incl. latency)", r["state_to_applied"]),
        f"missed deadlines: {r['missed_deadlines']}{_explained(r)}; prompts: {r['prompts']}",
    ]
    return "\n".join(lines)


def _explained(r: dict) -> str:
    n, m = r.get("late_wakeups"), r.get("late_wakeups_with_machine_stall")
    if not n:
        return ""
    seen = "no probe reported" if m is None else f"{m} with a host stall seen by the probes"
    return f" ({n} late wake-up{'s' if n != 1 else ''}, {seen})"


def plot_latency(r: dict, session_dir: str, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ticks = load_ticks(Path(session_dir) / "ticks.npz")
    session = read_log(sorted(Path(session_dir).glob("rgd-*.lcmlog"))[-1])
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    running = ticks["mode"] >= 2
    gen = ticks["generating"] > 0
    ax[0].hist(ticks["late"][running & ~gen] * 1e3, bins=50, alpha=0.7, label="idle")
    ax[0].hist(ticks["late"][running & gen] * 1e3, bins=50, alpha=0.7, label="generating")
    ax[0].set(title="loop wake-up lateness", xlabel="ms")
    ax[0].legend()
    ax[1].hist(ticks["infer"][running] * 1e3, bins=50, color="tab:green")
    ax[1].set(title="student inference in the loop", xlabel="ms")
    ax[2].hist(state_to_applied_ms(session), bins=40, color="tab:orange")
    ax[2].set(title="lowstate -> command applied", xlabel="ms")
    fig.tight_layout()
    p = Path(out)
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p


def write_json(r: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(r, indent=2))
