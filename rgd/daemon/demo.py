"""``rgd demo "PROMPT"``: sim + daemon, one prompt, an MP4 of the run and a summary."""

from __future__ import annotations

import time
from pathlib import Path

from pydantic import Field

from policies.observation import CONTROL_HZ
from rgd import protocol
from rgd.config import RgdConfig
from rgd.daemon.client import EVENT_NAMES
from rgd.daemon.harness import DaemonProcess, wait_prompt_end
from rgd.daemon.replay import Session, read_log, render_video, summarize
from rgd.daemon.tool_artifacts import DEFAULT_ARTIFACTS, resolve_tool_artifacts, stack_args
from rgd.machine_probe import cpu_times, steal_is_noisy, steal_pct
from rgd.protocol import DEFAULT_LCM_URL
from sim.config import G1SimConfig

FALL_HEIGHT_M = 0.45
VIDEO_LEAD_S = 0.5  # video starts this long before the daemon's first command
PERIOD_MS = 1000.0 / CONTROL_HZ


class DemoConfig(RgdConfig):
    """One prompt end to end, recorded."""

    prompt: str = Field(description="What the robot should do.")
    out: str = Field("run.mp4", description="MP4 to write.")
    strip: str | None = Field(
        None, description="Also write 8 frames of the video side by side to this PNG."
    )
    artifacts: str = Field(DEFAULT_ARTIFACTS, description="Artifact directory.")
    duration_s: float | None = Field(None, gt=0.0, le=30.0, description="Motion length [s].")
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (UDP multicast).")
    log_dir: str | None = Field(None, description="Keep the session log here.")
    gantry: bool | None = Field(
        None,
        description="Hang the robot on the sim's gantry (default: iff the student is untrained).",
    )
    settle_s: float = Field(
        3.0,
        ge=0.0,
        le=10.0,
        description="Keep recording after the motion [s] (the video ends when the demo stops "
        "the daemon, whose exit sends damping).",
    )
    timeout_s: float = Field(120.0, gt=0.0, description="Give up after this long [s].")


def run_demo(cfg: DemoConfig, echo=print) -> dict:
    t0 = time.monotonic()
    out_path = Path(cfg.out)
    log_dir = cfg.log_dir or str(out_path.with_name(out_path.stem + "_session"))
    artifacts, gantry = resolve_tool_artifacts(cfg.artifacts, cfg.gantry, echo)
    with DaemonProcess(artifacts, cfg.lcm_url, log_dir, **stack_args(gantry)) as d:
        echo("starting rgd sim + rgd serve ...")
        d.wait_state("IDLE", timeout=cfg.timeout_s)
        echo(f"robot idle after {time.monotonic() - t0:.1f} s; prompt: {cfg.prompt!r}")
        cpu_before = cpu_times()
        pid = d.client.send_prompt(cfg.prompt, cfg.duration_s)
        events = wait_prompt_end(d.client, pid, cfg.timeout_s)
        d.client.spin(cfg.settle_s)
        stop_us = time.time_ns() // 1000
        steal = steal_pct(cpu_before, cpu_times())
        rc = d.stop()
        log = d.log_file()
    # up to the stop: the daemon's exit sends damping and a standing robot then goes limp
    session = read_log(log).before(stop_us)
    summary = summarize(session)
    video = render_video(session.between(_video_start_us(session), None), cfg.out)
    if cfg.strip:
        from sim.render import frame_strip

        frame_strip(video, cfg.strip)
    kinds = [EVENT_NAMES.get(e.kind, "?") for e in events]
    by_kind = {EVENT_NAMES.get(e.kind, "?"): e for e in events}
    started = by_kind.get("started")
    ended = by_kind.get("finished") or by_kind.get("preempted") or by_kind.get("rejected")
    out = {
        "prompt": cfg.prompt,
        "artifacts": artifacts,
        "gantry": gantry,
        "events": kinds,
        "prompt_to_first_action_ms": round(started.since_prompt_ms, 1) if started else None,
        "first_token_ms": round(ended.first_token_ms, 1) if ended else None,
        "full_latent_ms": round(ended.full_latent_ms, 1) if ended else None,
        "motion_s": round(ended.motion_s, 2) if ended else None,
        "end_reason": ended.reason if ended else "no end event",
        "faults": summary["faults"],
        "pelvis_height_min": summary.get("pelvis_height_min"),
        "stayed_up": bool(
            summary.get("pelvis_height_min", 0.0) > FALL_HEIGHT_M and not summary["faults"]
        ),
        "timing": host_timing(summary, G1SimConfig().latency_ms, steal),
        "daemon_exit_code": rc,
        "video": str(video),
        "strip": cfg.strip,
        "log": str(log),
        "wall_s": round(time.monotonic() - t0, 1),
    }
    return out


def host_timing(summary: dict, window_ms: tuple[float, float], steal: float | None = None) -> dict:
    """Did this host keep the robot's time? A command that reaches the robot more than one
    control period after the sim's own delay window, a loop that skips ticks, or a hypervisor
    that ran other guests on our CPUs (``steal``, percent, prompt to stop) is the machine's
    doing, and a fall in such a run says little about the policy."""
    lat, period = summary["latency_ms"], summary["command_period_ms"]
    lat_p99, period_p99 = lat.get("p99"), period.get("p99")
    late = []
    if lat_p99 is not None and lat_p99 > window_ms[1] + PERIOD_MS:
        late.append(f"commands reached the robot {lat_p99:.0f} ms after publishing (p99)")
    if period_p99 is not None and period_p99 > 2 * PERIOD_MS:
        late.append(f"the control loop published {period_p99:.0f} ms apart (p99)")
    if steal_is_noisy(steal):
        late.append(f"the hypervisor took {steal:g} % of the CPU time (steal)")
    return {
        "latency_ms": lat,
        "sim_latency_window_ms": list(window_ms),
        "command_period_ms": period,
        "deadline_misses": summary["deadline_misses"],
        "cpu_steal_pct": steal,
        "host_late": "; ".join(late) or None,
    }


def _video_start_us(session: Session) -> int | None:
    """Shortly before the daemon's first command: until then the sim holds the robot still
    while the daemon loads (11 of a 20 s session on a quiet machine), which the video skips."""
    first = session.first_stamp(protocol.LOWCMD)
    return None if first is None else first - int(VIDEO_LEAD_S * 1e6)


def format_demo(d: dict) -> str:
    return "\n".join(
        [
            f"prompt            {d['prompt']!r}",
            f"artifacts         {d['artifacts']}" + (" (on the gantry)" if d["gantry"] else ""),
            f"events            {' -> '.join(d['events']) or '-'}",
            f"prompt -> motion  {d['prompt_to_first_action_ms']} ms "
            f"(first token {d['first_token_ms']} ms, full latent {d['full_latent_ms']} ms)",
            f"motion            {d['motion_s']} s"
            + (f" ({d['end_reason']})" if d["end_reason"] else ""),
            f"stayed up         {d['stayed_up']} (pelvis min {d['pelvis_height_min']} m; faults: "
            f"{'; '.join(d['faults']) or 'none'})",
            _format_timing(d["timing"], d["log"]),
            f"video             {d['video']}",
            f"session log       {d['log']}",
        ]
    )


def _format_timing(t: dict, log: str) -> str:
    lat, period, (lo, hi) = t["latency_ms"], t["command_period_ms"], t["sim_latency_window_ms"]
    line = (
        f"timing            command -> applied p50 {_or_dash(lat.get('p50'), '.1f')} / p99 "
        f"{_or_dash(lat.get('p99'), '.1f')} ms (the sim adds {lo:g}-{hi:g}),\n"
        f"                  period p99 {_or_dash(period.get('p99'), '.1f')} ms, "
        f"{_or_dash(t['deadline_misses'])} missed deadlines, "
        f"CPU steal {_or_dash(t.get('cpu_steal_pct'), unit=' %')}"
    )
    if t["host_late"]:
        line += (
            f"\nWARNING           this host ran late: {t['host_late']}. A fall in this run "
            f"may be the machine's, not the policy's (`rgd replay {log} --plot p.png`)."
        )
    return line


def _or_dash(v: float | None, spec: str = "g", unit: str = "") -> str:
    """``v`` formatted, or ``-`` for a figure the session did not have."""
    return "-" if v is None else f"{v:{spec}}{unit}"
