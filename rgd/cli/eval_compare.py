"""``rgd eval pipeline`` and ``rgd eval ablations``: the paper's comparisons on this machine;
a thin layer over ``train.compare.pipeline.run_eval_pipeline`` and
``train.compare.ablations.run_eval_ablations``."""

from __future__ import annotations

from typing import Annotated

import typer

from rgd.cli.app import fail
from rgd.cli.eval_group import eval_app
from train.compare.config import EvalAblationsConfig, EvalPipelineConfig

_P = EvalPipelineConfig.help
_A = EvalAblationsConfig.help
Quiet = Annotated[bool, typer.Option("--quiet", help="No progress messages.")]


def _echo(quiet: bool):
    from rich.console import Console

    err = Console(stderr=True)
    return (lambda m: None) if quiet else (lambda m: err.print(m, highlight=False))


def _config(kind: str, quick: bool, preset: str | None, over: dict):
    from pydantic import ValidationError

    import train.compare.config  # noqa: F401  (registers the presets)
    from rgd.config import preset as get_preset

    name = preset or ("quick" if quick else "default")
    try:
        return get_preset(kind, name, **{k: v for k, v in over.items() if v is not None})
    except (KeyError, ValidationError) as e:
        fail(f"invalid options: {e}")


def _ints(text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        fail(f"expected comma-separated integers, got {text!r}")


@eval_app.command("pipeline")
def pipeline_cmd(
    quick: Annotated[bool, typer.Option("--quick", help=_P("quick"))] = False,
    prompts: Annotated[int | None, typer.Option(help=_P("prompts"))] = None,
    latent_artifacts: Annotated[str | None, typer.Option(help=_P("latent_artifacts"))] = None,
    explicit_artifacts: Annotated[str | None, typer.Option(help=_P("explicit_artifacts"))] = None,
    data: Annotated[str | None, typer.Option(help=_P("data"))] = None,
    split: Annotated[str | None, typer.Option(help=_P("split"))] = None,
    lcm: Annotated[bool, typer.Option("--lcm/--no-lcm", help=_P("through_lcm"))] = True,
    retarget: Annotated[str | None, typer.Option(help=_P("retarget"))] = None,
    json_path: Annotated[str | None, typer.Option("--json", help=_P("json_path"))] = None,
    markdown: Annotated[str | None, typer.Option(help=_P("markdown"))] = None,
    work_dir: Annotated[str | None, typer.Option(help=_P("work_dir"))] = None,
    seed: Annotated[int | None, typer.Option(help=_P("seed"))] = None,
    gantry: Annotated[bool | None, typer.Option("--gantry/--no-gantry", help=_P("gantry"))] = None,
    lcm_url: Annotated[str | None, typer.Option(help=_P("lcm_url"))] = None,
    timeout: Annotated[float | None, typer.Option(help=_P("timeout_s"))] = None,
    preset: Annotated[str | None, typer.Option(help="Preset: quick or default.")] = None,
    quiet: Quiet = False,
) -> None:
    """Latent (implicit) vs explicit pipeline: time cost per stage, tracking (Table 3)."""
    over = {"prompts": prompts, "latent_artifacts": latent_artifacts,
            "explicit_artifacts": explicit_artifacts, "data": data, "split": split,
            "through_lcm": lcm, "retarget": retarget, "json_path": json_path,
            "markdown": markdown, "work_dir": work_dir, "seed": seed, "gantry": gantry,
            "lcm_url": lcm_url, "timeout_s": timeout}  # fmt: skip
    cfg = _config("eval.pipeline", quick, preset, over)
    from policies.manifest import ArtifactError
    from sim.g1_motion import MotionFileError
    from train.compare.pipeline import run_eval_pipeline

    try:
        res = run_eval_pipeline(cfg, echo=_echo(quiet))
    except (FileNotFoundError, MotionFileError, ArtifactError, ValueError) as e:
        fail(str(e))
    except (RuntimeError, TimeoutError) as e:
        fail(f"pipeline evaluation failed: {e}", code=1)
    typer.echo(res["markdown"])
    if cfg.json_path:
        typer.echo(f"written: {cfg.json_path}")


@eval_app.command("ablations")
def ablations_cmd(
    quick: Annotated[bool, typer.Option("--quick", help=_A("quick"))] = False,
    diffusion_artifacts: Annotated[str | None, typer.Option(help=_A("diffusion_artifacts"))] = None,
    mlp_artifacts: Annotated[str | None, typer.Option(help=_A("mlp_artifacts"))] = None,
    data: Annotated[str | None, typer.Option(help=_A("data"))] = None,
    split: Annotated[str | None, typer.Option(help=_A("split"))] = None,
    clips: Annotated[int | None, typer.Option(help=_A("clips"))] = None,
    start: Annotated[str | None, typer.Option(help=_A("start"))] = None,
    heldout: Annotated[
        str | None, typer.Option("--heldout", help="Comma-separated held-out families.")
    ] = None,
    heldout_split: Annotated[str | None, typer.Option(help=_A("heldout_split"))] = None,
    ddim_steps: Annotated[
        str | None, typer.Option(help="Comma-separated DDIM step counts of the curve.")
    ] = None,
    experts: Annotated[
        str | None, typer.Option(help="Comma-separated expert counts ('' : not run).")
    ] = None,
    cas: Annotated[bool | None, typer.Option("--cas/--no-cas", help=_A("cas"))] = None,
    latency_iters: Annotated[int | None, typer.Option(help=_A("latency_iters"))] = None,
    teacher_preset: Annotated[str | None, typer.Option(help=_A("teacher_preset"))] = None,
    teacher_iters: Annotated[int | None, typer.Option(help=_A("teacher_iters"))] = None,
    head: Annotated[bool | None, typer.Option("--head/--no-head", help=_A("head"))] = None,
    language_run: Annotated[str | None, typer.Option(help=_A("language_run"))] = None,
    head_steps: Annotated[int | None, typer.Option(help=_A("head_steps"))] = None,
    dit_depth: Annotated[int | None, typer.Option(help=_A("dit_depth"))] = None,
    head_replications: Annotated[int | None, typer.Option(help=_A("head_replications"))] = None,
    json_path: Annotated[str | None, typer.Option("--json", help=_A("json_path"))] = None,
    markdown: Annotated[str | None, typer.Option(help=_A("markdown"))] = None,
    plot: Annotated[str | None, typer.Option(help=_A("plot"))] = None,
    work_dir: Annotated[str | None, typer.Option(help=_A("work_dir"))] = None,
    seed: Annotated[int | None, typer.Option(help=_A("seed"))] = None,
    preset: Annotated[str | None, typer.Option(help="Preset: quick or default.")] = None,
    quiet: Quiet = False,
) -> None:
    """Diffusion vs MLP, held-out families, DDIM steps curve, CAS on/off, experts, heads."""
    from train.data.heldout import parse_families

    fams = parse_families(heldout) if heldout else None
    over = {"diffusion_artifacts": diffusion_artifacts, "mlp_artifacts": mlp_artifacts,
            "data": data, "split": split, "clips": clips, "start": start, "heldout_families": fams,
            "heldout_split": heldout_split,
            "ddim_steps": _ints(ddim_steps), "experts": _ints(experts), "cas": cas,
            "latency_iters": latency_iters,
            "teacher_preset": teacher_preset, "teacher_iters": teacher_iters, "head": head,
            "language_run": language_run, "head_steps": head_steps, "dit_depth": dit_depth,
            "head_replications": head_replications, "json_path": json_path,
            "markdown": markdown, "plot": plot, "work_dir": work_dir, "seed": seed}  # fmt: skip
    cfg = _config("eval.ablations", quick, preset, over)
    from policies.manifest import ArtifactError
    from sim.g1_motion import MotionFileError
    from train.compare.ablations import run_eval_ablations

    try:
        res = run_eval_ablations(cfg, echo=_echo(quiet))
    except (FileNotFoundError, MotionFileError, ArtifactError, ValueError) as e:
        fail(str(e))
    except (RuntimeError, TimeoutError) as e:
        fail(f"ablations failed: {e}", code=1)
    typer.echo(res["markdown"])
    if cfg.json_path:
        typer.echo(f"written: {cfg.json_path}")
