"""``rgd serve`` and the client commands: ``rgd prompt``, ``rgd status``, ``rgd estop``,
``rgd reset``, ``rgd stop``."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from rgd.cli.app import app, fail, options
from rgd.daemon.config import ServeConfig
from rgd.protocol import DEFAULT_LCM_URL

_H = ServeConfig.help
UrlOpt = Annotated[str, typer.Option("--lcm-url", help="LCM URL (UDP multicast).")]


@app.command("serve")
def serve_cmd(
    sim: Annotated[bool, typer.Option("--sim", help=_H("sim"))] = False,
    artifacts: Annotated[str, typer.Option(help=_H("artifacts"))] = "artifacts/default",
    pipeline: Annotated[str, typer.Option(help=_H("pipeline"))] = "latent",
    retarget: Annotated[str, typer.Option(help=_H("retarget"))] = "fast",
    rate: Annotated[float, typer.Option(help=_H("rate_hz"))] = 50.0,
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
    log_dir: Annotated[str | None, typer.Option(help=_H("log_dir"))] = None,
    idle_control: Annotated[str, typer.Option(help=_H("idle_control"))] = "stand",
    idle_prompt: Annotated[str, typer.Option(help=_H("idle_prompt"))] = "stand still",
    settle_max_s: Annotated[float, typer.Option(help=_H("settle_max_s"))] = 2.0,
    settle_latent: Annotated[str, typer.Option(help=_H("settle_latent"))] = "idle",
    duration: Annotated[float | None, typer.Option(help=_H("duration_s"))] = None,
    cpu: Annotated[int | None, typer.Option(help=_H("cpu"))] = None,
    rt_priority: Annotated[int | None, typer.Option(help=_H("rt_priority"))] = None,
    generator_sched: Annotated[str, typer.Option(help=_H("generator_sched"))] = "idle",
    generator_nice: Annotated[int, typer.Option(help=_H("generator_nice"))] = 10,
    first_token_timeout: Annotated[float, typer.Option(help=_H("first_token_timeout_s"))] = 10.0,
    noise: Annotated[str, typer.Option(help=_H("noise"))] = "zero",
    seed: Annotated[int, typer.Option(help=_H("seed"))] = 0,
    sim_arg: Annotated[
        list[str] | None, typer.Option("--sim-arg", help="Extra `rgd sim` argument (repeat).")
    ] = None,
) -> None:
    """Run the controller daemon: fixed-rate LCM loop, safety state machine, prompts."""
    from rgd.daemon.server import run_serve

    cfg = options(
        ServeConfig,
        "serve",
        sim=sim,
        artifacts=artifacts,
        pipeline=pipeline,
        retarget=retarget,
        rate_hz=rate,
        lcm_url=lcm_url,
        log_dir=log_dir,
        idle_control=idle_control,
        idle_prompt=idle_prompt,
        settle_max_s=settle_max_s,
        settle_latent=settle_latent,
        duration_s=duration,
        cpu=cpu,
        rt_priority=rt_priority,
        generator_sched=generator_sched,
        generator_nice=generator_nice,
        first_token_timeout_s=first_token_timeout,
        noise=noise,
        seed=seed,
        sim_args=tuple(sim_arg or ()),
    )
    raise typer.Exit(run_serve(cfg))


@app.command("prompt")
def prompt_cmd(
    text: Annotated[str, typer.Argument(help="What the robot should do.")],
    duration: Annotated[
        float | None, typer.Option(help="Motion length [s] (default: predicted).")
    ] = None,
    wait: Annotated[bool, typer.Option("--wait", help="Wait until the motion ends.")] = False,
    timeout: Annotated[float, typer.Option(help="Give up waiting after this long [s].")] = 60.0,
    seed: Annotated[
        int | None,
        typer.Option(
            min=0,
            help="Generation seed: the same text, duration and seed give the same motion "
            "(default: the daemon's --seed; the accepted line prints the one used).",
        ),
    ] = None,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print each event as a line of JSON (all its fields).")
    ] = False,
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
) -> None:
    """Send a prompt to the daemon and print accepted / started / finished with timings
    (exit 1: rejected, or with --wait not finished; 3: no daemon; 4: timed out)."""
    from rgd.daemon.client import NoDaemon, run_prompt

    try:
        res = run_prompt(
            lcm_url, text, duration, wait, timeout, echo=typer.echo, seed=seed, as_json=json_out
        )
    except NoDaemon as e:
        fail(str(e), code=3)
    except TimeoutError as e:
        fail(str(e), code=4)
    if "rejected" in res.kinds:
        raise typer.Exit(1)
    if wait and "finished" not in res.kinds:
        raise typer.Exit(1)


@app.command("status")
def status_cmd(
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
    json_out: Annotated[bool, typer.Option("--json", help="Print the status as JSON.")] = False,
    watch: Annotated[bool, typer.Option("--watch", help="Keep printing (Ctrl-C to stop).")] = False,
) -> None:
    """Print the daemon's state, loop rate, jitter, misses, state age, inference, faults."""
    from rgd.daemon.client import Client, NoDaemon, describe_status

    c = Client(lcm_url)
    try:
        while True:
            s = c.status()
            if json_out:
                typer.echo(json.dumps({k: getattr(s, k) for k in s.__slots__}))
            else:
                typer.echo(describe_status(s) + ("\n" if watch else ""))
            if not watch:
                break
            c.spin(1.0)
    except NoDaemon as e:
        fail(str(e), code=3)
    except KeyboardInterrupt:
        pass


def _control(command: int, expect, what: str, lcm_url: str) -> None:
    from rgd.daemon.client import Client, NoDaemon

    try:
        s = Client(lcm_url).control(command, expect)
    except NoDaemon as e:
        fail(str(e), code=3)
    except TimeoutError as e:
        fail(f"{what}: {e}", code=4)
    typer.echo(
        f"{what}: daemon now {s.state_name}" + (f" ({s.fault_reason})" if s.fault_reason else "")
    )


@app.command("estop")
def estop_cmd(lcm_url: UrlOpt = DEFAULT_LCM_URL) -> None:
    """Emergency stop: damping now, latched until `rgd reset`."""
    import lcm_types as T

    _control(T.control_t.ESTOP, lambda s: s.state == T.status_t.DAMP, "estop", lcm_url)


@app.command("reset")
def reset_cmd(lcm_url: UrlOpt = DEFAULT_LCM_URL) -> None:
    """Leave damping through the stand-up ramp."""
    import lcm_types as T

    _control(T.control_t.RESET, lambda s: s.state != T.status_t.DAMP, "reset", lcm_url)


@app.command("stop")
def stop_cmd(lcm_url: UrlOpt = DEFAULT_LCM_URL) -> None:
    """End the current motion and go back to idle."""
    import lcm_types as T

    _control(T.control_t.STOP, lambda s: s.state != T.status_t.EXECUTE, "stop", lcm_url)
