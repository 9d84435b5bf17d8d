"""``rgd eval tracking``: tracking metrics of a student artifact, in-process or through the
LCM stack; a thin layer over ``train.eval_tracking.runner.run_eval_tracking``."""

from __future__ import annotations

from typing import Annotated

import typer

from rgd.cli.app import fail
from rgd.cli.eval_group import eval_app
from train.eval_tracking.config import EvalTeacherConfig, EvalTrackingConfig

_H = EvalTrackingConfig.help


def _config(kind: str, preset: str, over: dict):
    """The ``kind`` preset with the options given (None: not given); bad ones end the command."""
    from pydantic import ValidationError

    import train.eval_tracking.config  # noqa: F401  (registers the presets)
    from rgd.config import preset as get_preset

    try:
        return get_preset(kind, preset, **{k: v for k, v in over.items() if v is not None})
    except (KeyError, ValidationError) as e:
        fail(f"invalid options: {e}")


def _families(text: str | None) -> tuple[str, ...] | None:
    from train.data.heldout import parse_families

    return parse_families(text) if text else None


def _where(res: dict) -> str:
    """The clips a table covers: the split, and the families if only some were tracked."""
    fams = res.get("only_families")
    return f"{res['split']}: {', '.join(fams)}" if fams else res["split"]


def _echo(quiet: bool):
    from rich.console import Console

    err = Console(stderr=True)
    return (lambda m: None) if quiet else (lambda m: err.print(m, highlight=False))


def _report(res: dict, title: str, json_path: str | None) -> None:
    from rich.console import Console

    from train.eval_tracking.report import host_line, table

    Console().print(table(res, title))
    if line := host_line(res.get("host")):
        typer.echo(line)
    for tag, p in res.get("videos", {}).items():
        typer.echo(f"video ({tag}): {p}")
    if json_path:
        typer.echo(f"written: {json_path}")


@eval_app.command("tracking")
def tracking_cmd(
    artifacts: Annotated[str, typer.Option(help=_H("artifacts"))],
    data: Annotated[str | None, typer.Option(help=_H("data"))] = None,
    split: Annotated[str | None, typer.Option(help=_H("split"))] = None,
    families: Annotated[str | None, typer.Option(help=_H("families"))] = None,
    through_lcm: Annotated[bool, typer.Option("--through-lcm", help=_H("through_lcm"))] = False,
    clips: Annotated[int | None, typer.Option(help=_H("clips"))] = None,
    json_path: Annotated[str | None, typer.Option("--json", help=_H("json_path"))] = None,
    video_dir: Annotated[str | None, typer.Option(help=_H("video_dir"))] = None,
    latents: Annotated[str | None, typer.Option(help=_H("latents"))] = None,
    autoencoder: Annotated[str | None, typer.Option(help=_H("autoencoder"))] = None,
    reference: Annotated[str | None, typer.Option(help=_H("reference"))] = None,
    retarget: Annotated[str | None, typer.Option(help=_H("retarget"))] = None,
    start: Annotated[str | None, typer.Option(help=_H("start"))] = None,
    preset: Annotated[str, typer.Option(help="Preset: quick, default or paper.")] = "default",
    seed: Annotated[int | None, typer.Option(help=_H("seed"))] = None,
    sim_seed: Annotated[int | None, typer.Option(help=_H("sim_seed"))] = None,
    ensemble: Annotated[str | None, typer.Option(help=_H("ensemble"))] = None,
    gantry: Annotated[bool, typer.Option("--gantry", help=_H("gantry"))] = False,
    lcm_url: Annotated[str | None, typer.Option(help=_H("lcm_url"))] = None,
    log_dir: Annotated[str | None, typer.Option(help=_H("log_dir"))] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress messages.")] = False,
) -> None:
    """Success, E_mpjpe (rad) and E_mpkpe (m) overall and per family; JSON; MP4s."""
    from policies.manifest import ArtifactError
    from sim.g1_motion import MotionFileError
    from train.language.models import ModelFileError
    from train.student.latents import LatentError

    over = {"artifacts": artifacts, "data": data, "split": split, "through_lcm": through_lcm,
            "families": _families(families),
            "clips": clips, "json_path": json_path, "video_dir": video_dir, "latents": latents,
            "autoencoder": autoencoder, "reference": reference, "retarget": retarget,
            "seed": seed, "sim_seed": sim_seed, "gantry": gantry or None, "start": start,
            "ensemble": ensemble, "lcm_url": lcm_url, "log_dir": log_dir}  # fmt: skip
    cfg = _config("eval.tracking", preset, over)
    from train.eval_tracking.runner import run_eval_tracking

    try:
        res = run_eval_tracking(cfg, echo=_echo(quiet))
    except (FileNotFoundError, MotionFileError, ArtifactError, ModelFileError, LatentError) as e:
        fail(str(e))
    except (RuntimeError, TimeoutError) as e:
        fail(f"tracking evaluation failed: {e}", code=1)
    title = f"tracking: {res['artifact_name']} ({res['student']}, {res['mode']}, {_where(res)})"
    _report(res, title, cfg.json_path)


_HT = EvalTeacherConfig.help


@eval_app.command("teacher")
def teacher_cmd(
    teacher: Annotated[str, typer.Option(help=_HT("teacher"))],
    data: Annotated[str | None, typer.Option(help=_HT("data"))] = None,
    split: Annotated[str | None, typer.Option(help=_HT("split"))] = None,
    families: Annotated[str | None, typer.Option(help=_HT("families"))] = None,
    clips: Annotated[int | None, typer.Option(help=_HT("clips"))] = None,
    physics: Annotated[str | None, typer.Option(help=_HT("physics"))] = None,
    latency_ms: Annotated[str | None, typer.Option("--latency", help=_HT("latency_ms"))] = None,
    json_path: Annotated[str | None, typer.Option("--json", help=_HT("json_path"))] = None,
    video_dir: Annotated[str | None, typer.Option(help=_HT("video_dir"))] = None,
    preset: Annotated[str, typer.Option(help="Preset: quick, default or paper.")] = "default",
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress messages.")] = False,
) -> None:
    """A teacher checkpoint on held-out clips: success, E_mpjpe, E_mpkpe per family; JSON."""
    from pydantic import ValidationError

    from sim.g1_motion import MotionFileError

    over = {"teacher": teacher, "data": data, "split": split, "clips": clips,
            "families": _families(families),
            "physics": physics, "latency_ms": latency_ms, "json_path": json_path,
            "video_dir": video_dir}  # fmt: skip
    cfg = _config("eval.teacher", preset, over)
    from train.eval_tracking.teacher import run_eval_teacher

    try:
        res = run_eval_teacher(cfg, echo=_echo(quiet))
    except (FileNotFoundError, MotionFileError, ValidationError, KeyError) as e:
        fail(str(e))
    hz = f"{res['physics_dt'] * 1e3:g} ms, {res['lowlevel_hz']:g} Hz"
    _report(res, f"tracking: teacher {res['teacher']} ({_where(res)}, {hz})", cfg.json_path)
