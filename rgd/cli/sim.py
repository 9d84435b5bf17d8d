"""``rgd sim``: the emulated G1 low level over LCM (option help from ``SimRunConfig``)."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from rgd.cli.app import app, fail, options
from sim.config import G1SimConfig, SimRunConfig

_S = G1SimConfig.help
_R = SimRunConfig.help


@app.command("sim")
def sim_cmd(
    lcm_url: Annotated[str, typer.Option(help=_R("lcm_url"))] = SimRunConfig().lcm_url,
    unpaced: Annotated[
        bool, typer.Option("--unpaced", help="Run as fast as possible (no real-time pacing).")
    ] = False,
    duration: Annotated[float | None, typer.Option(help=_R("duration_s"))] = None,
    latency_ms: Annotated[str, typer.Option(help=_S("latency_ms"))] = "18:30",
    drop: Annotated[float, typer.Option(help=_S("drop_prob"))] = 0.0,
    seed: Annotated[int, typer.Option(help=_S("seed"))] = 0,
    start: Annotated[str, typer.Option(help=_S("start"))] = "stand",
    motor_timeout: Annotated[float, typer.Option(help=_S("motor_timeout_s"))] = 0.1,
    robot_xml: Annotated[str | None, typer.Option(help=_S("robot_xml"))] = None,
    truth_hz: Annotated[float, typer.Option(help=_R("truth_hz"))] = 50.0,
    gantry: Annotated[bool, typer.Option("--gantry", help=_S("gantry"))] = False,
    viewer: Annotated[bool, typer.Option("--viewer", help=_R("viewer"))] = False,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout at exit.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No live status line.")] = False,
    rt_priority: Annotated[int | None, typer.Option(help=_R("rt_priority"))] = None,
) -> None:
    """Run the simulated G1 low-level controller (500 Hz MuJoCo, LCM, 18-30 ms latency)."""
    from pydantic import ValidationError

    try:
        cfg = SimRunConfig(
            sim=G1SimConfig(
                latency_ms=latency_ms,
                drop_prob=drop,
                seed=seed,
                start=start,
                motor_timeout_s=motor_timeout,
                robot_xml=robot_xml,
                gantry=gantry,
            ),
            lcm_url=lcm_url,
            paced=not unpaced,
            duration_s=duration,
            truth_hz=truth_hz,
            viewer=viewer,
            status_line=not quiet,
            rt_priority=rt_priority,
        )
    except (ValidationError, ValueError) as e:
        fail(f"invalid sim options: {e}")
    from sim.lcm_bridge import run_sim

    summary = run_sim(cfg)
    if json_out:
        typer.echo(json.dumps(summary))
    else:
        typer.echo(
            f"rgd sim: {summary['sim_time_s']:.2f} s simulated in {summary['wall_time_s']:.2f} s "
            f"(rtf {summary['rtf']}), state {summary['state_rate_hz']} Hz, pelvis min "
            f"{summary['pelvis_height_min']:.3f} m, fell={summary['fell']}, commands "
            f"{summary['commands']['applied']} applied / {summary['commands']['rejected']} "
            "rejected",
            err=True,
        )


@app.command("netem")
def netem_cmd(
    robot_url: Annotated[str, typer.Option(help="LCM URL of the robot (rgd sim).")],
    controller_url: Annotated[str, typer.Option(help="LCM URL of the controller (rgd serve).")],
    drop_state: Annotated[float, typer.Option(help="Lowstate loss probability.")] = 0.0,
    drop_cmd: Annotated[float, typer.Option(help="Lowcmd loss probability.")] = 0.0,
    stall_at: Annotated[float | None, typer.Option(help="Hold all traffic from here [s].")] = None,
    stall: Annotated[float, typer.Option(help="Length of the stall [s].")] = 0.0,
    clock_jump_at: Annotated[
        float | None, typer.Option(help="Shift lowstate utime from here [s].")
    ] = None,
    clock_jump: Annotated[float, typer.Option(help="utime shift [s].")] = 0.0,
    duration: Annotated[float | None, typer.Option(help="Stop after [s].")] = None,
    seed: Annotated[int, typer.Option(help="Seed for loss draws.")] = 0,
    armed: Annotated[
        bool, typer.Option(help="Impair from the start (--no-armed: wait for SIGUSR1).")
    ] = True,
) -> None:
    """Relay robot <-> controller LCM traffic with loss, stalls and clock jumps (fault tests)."""
    import signal

    from sim.netem import Netem, NetemConfig

    cfg = options(
        NetemConfig, "netem", robot_url=robot_url, controller_url=controller_url,
        drop_state=drop_state, drop_cmd=drop_cmd, stall_at_s=stall_at, stall_s=stall,
        clock_jump_at_s=clock_jump_at, clock_jump_s=clock_jump, duration_s=duration, seed=seed,
        armed=armed,
    )  # fmt: skip
    n = Netem(cfg)
    signal.signal(signal.SIGUSR1, lambda signum, frame: n.arm())

    def stop(signum, frame):
        n.stop = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    typer.echo(json.dumps(n.run()))
