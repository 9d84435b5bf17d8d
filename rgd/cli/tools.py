"""``rgd demo``, ``rgd latency``, ``rgd replay``, ``rgd soak`` and ``rgd spy``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from rgd.cli.app import app, fail, options
from rgd.protocol import DEFAULT_LCM_URL

UrlOpt = Annotated[str, typer.Option("--lcm-url", help="LCM URL (UDP multicast).")]
ArtOpt = Annotated[
    str,
    typer.Option(
        help="Artifact directory (without trained artifacts/default: untrained placeholders, "
        "announced)."
    ),
]
RtOpt = Annotated[
    int | None, typer.Option(help="SCHED_FIFO priority for the daemon loop and the sim.")
]
GantryOpt = Annotated[
    bool | None,
    typer.Option(
        "--gantry/--no-gantry",
        help="Hang the robot on the sim's gantry [default: iff the student is untrained].",
    ),
]


@app.command("demo")
def demo_cmd(
    prompt: Annotated[str, typer.Argument(help="What the robot should do.")],
    out: Annotated[str, typer.Option(help="MP4 to write.")] = "run.mp4",
    strip: Annotated[
        str | None, typer.Option(help="Also write 8 frames side by side to this PNG.")
    ] = None,
    artifacts: ArtOpt = "artifacts/default",
    duration: Annotated[float | None, typer.Option(help="Motion length [s].")] = None,
    log_dir: Annotated[str | None, typer.Option(help="Keep the session log here.")] = None,
    gantry: GantryOpt = None,
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Start sim + daemon, run one prompt, write an MP4 of it and print a summary."""
    from rgd.daemon.demo import DemoConfig, format_demo, run_demo

    cfg = options(
        DemoConfig,
        "demo",
        prompt=prompt,
        out=out,
        strip=strip,
        artifacts=artifacts,
        duration_s=duration,
        log_dir=log_dir,
        lcm_url=lcm_url,
        gantry=gantry,
    )
    try:
        res = run_demo(cfg, echo=lambda m: typer.echo(m, err=True))
    except (RuntimeError, TimeoutError) as e:
        fail(f"demo failed: {e}", code=1)
    typer.echo(json.dumps(res) if json_out else format_demo(res))


@app.command("latency")
def latency_cmd(
    duration: Annotated[float, typer.Option(help="Seconds with the daemon, half idle.")] = 20.0,
    json_path: Annotated[
        str | None, typer.Option("--json", help="Write figures to this JSON.")
    ] = None,
    plot: Annotated[str | None, typer.Option(help="Write histograms to this PNG.")] = None,
    artifacts: ArtOpt = "artifacts/default",
    student_iters: Annotated[int, typer.Option(help="Student calls per DDIM setting.")] = 2000,
    student_cold_iters: Annotated[
        int, typer.Option(help="Student calls one control period apart (caches gone cold).")
    ] = 250,
    log_dir: Annotated[str | None, typer.Option(help="Keep the session here.")] = None,
    gantry: GantryOpt = None,
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
    rt_priority: RtOpt = None,
) -> None:
    """Measure student inference, LCM latency, loop jitter, prompt -> action, state -> applied."""
    import tempfile

    from rgd.daemon.latency import (
        LatencyConfig,
        format_table,
        plot_latency,
        run_latency,
        write_json,
    )

    tmp = None if log_dir else tempfile.TemporaryDirectory(prefix="rgd-latency-")
    cfg = options(
        LatencyConfig,
        "latency",
        artifacts=artifacts,
        duration_s=duration,
        student_iters=student_iters,
        student_cold_iters=student_cold_iters,
        gantry=gantry,
        rt_priority=rt_priority,
        lcm_url=lcm_url,
        log_dir=log_dir or tmp.name,
    )
    try:
        res = run_latency(cfg, echo=lambda m: typer.echo(m, err=True))
    except (RuntimeError, TimeoutError) as e:
        fail(f"latency run failed: {e}", code=1)
    typer.echo(format_table(res))
    if json_path:
        write_json(res, json_path)
    if plot:
        plot_latency(res, res["session"], plot)


@app.command("replay")
def replay_cmd(
    log: Annotated[str, typer.Argument(help="An LCM event log written by rgd serve.")],
    plot: Annotated[str | None, typer.Option(help="Write a plot (PNG).")] = None,
    video: Annotated[str | None, typer.Option(help="Render the recorded robot to MP4.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Summarize a session log: states, faults, command jitter, latency; plot or render it."""
    from rgd.daemon.replay import plot as plot_session
    from rgd.daemon.replay import read_log, render_video, summarize

    try:
        s = read_log(log)
    except (OSError, ValueError) as e:
        fail(f"cannot read {log}: {e}")
    res = summarize(s)
    if json_out:
        typer.echo(json.dumps(res, default=dict))
    else:
        for k, v in res.items():
            typer.echo(f"{k:22s} {v}")
    if plot:
        plot_session(s, plot)
    if video:
        render_video(s, video)


@app.command("soak")
def soak_cmd(
    minutes: Annotated[float, typer.Option(help="How long to run [min].")] = 2.0,
    json_path: Annotated[
        str | None, typer.Option("--json", help="Write figures to this JSON.")
    ] = None,
    artifacts: ArtOpt = "artifacts/default",
    prompt_every: Annotated[float, typer.Option(help="Prompt period [s].")] = 4.0,
    gantry: GantryOpt = None,
    log_dir: Annotated[str | None, typer.Option(help="Keep the session here.")] = None,
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
    rt_priority: RtOpt = None,
) -> None:
    """Run sim + daemon with prompts for a while; report memory, misses, jitter, faults."""
    from rgd.daemon.soak import SoakConfig, run_soak

    cfg = options(
        SoakConfig,
        "soak",
        minutes=minutes,
        artifacts=artifacts,
        prompt_every_s=prompt_every,
        gantry=gantry,
        log_dir=log_dir,
        lcm_url=lcm_url,
        rt_priority=rt_priority,
    )
    try:
        res = run_soak(cfg, echo=lambda m: typer.echo(m, err=True))
    except (RuntimeError, TimeoutError) as e:
        fail(f"soak failed: {e}", code=1)
    for k in (
        "minutes",
        "artifacts",
        "gantry",
        "missed_deadlines",
        "rss_growth_pct",
        "faults",
        "prompts_ok",
        "prompts_rejected",
        "prompt_outcomes",
        "jitter_p99_ms",
        "final_state",
    ):
        typer.echo(f"{k:18s} {res[k]}")
    if json_path:
        Path(json_path).write_text(json.dumps(res, indent=2))


@app.command("spy")
def spy_cmd(
    lcm_url: UrlOpt = DEFAULT_LCM_URL,
    print_classpath: Annotated[
        bool,
        typer.Option(
            "--print-classpath",
            help="Only print the CLASSPATH with rgd's types, for any LCM Java tool "
            "(CLASSPATH=$(rgd spy --print-classpath) lcm-logplayer-gui LOG).",
        ),
    ] = False,
    rebuild: Annotated[bool, typer.Option(help="Rebuild the types jar.")] = False,
) -> None:
    """lcm-spy with rgd's message types: every channel decoded, field by field (the types
    are compiled to a jar once, with lcm-gen -j and the JDK's javac)."""
    import os

    from rgd.lcm_java import JavaToolsError, build_types_jar, spy_command, tool_classpath

    try:
        jar = build_types_jar(force=rebuild)
        if print_classpath:
            typer.echo(tool_classpath(jar))
            return
        argv, env = spy_command(lcm_url, jar)
    except JavaToolsError as e:
        fail(str(e))
    os.execvpe(argv[0], argv, env)
