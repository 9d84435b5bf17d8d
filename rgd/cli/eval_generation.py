"""``rgd eval generation``: Guo et al.'s text-to-motion metrics of a generator run.

A thin typer layer over ``train.language.generation_eval.run_eval_generation``; prints the
Table-1-shaped Markdown and writes it with the JSON under ``--out`` (default GENERATOR/eval).
"""

from __future__ import annotations

from typing import Annotated

import typer

from rgd.cli.app import fail
from rgd.cli.eval_group import eval_app
from train.language.config import EvalGenerationConfig

_H = EvalGenerationConfig.help


@eval_app.command("generation")
def generation_cmd(
    generator: Annotated[str, typer.Option(help=_H("generator"))],
    evaluator: Annotated[str, typer.Option(help=_H("evaluator"))],
    preset: Annotated[str, typer.Option(help="Preset: quick, default or paper.")] = "default",
    replications: Annotated[int | None, typer.Option(help=_H("replications"))] = None,
    render: Annotated[int | None, typer.Option(help=_H("render"))] = None,
    data: Annotated[str | None, typer.Option(help=_H("data"))] = None,
    split: Annotated[str | None, typer.Option(help=_H("split"))] = None,
    out: Annotated[str | None, typer.Option(help=_H("out"))] = None,
    seed: Annotated[int | None, typer.Option(help=_H("seed"))] = None,
    max_items: Annotated[int | None, typer.Option(help=_H("max_items"))] = None,
    mm_texts: Annotated[int | None, typer.Option(help=_H("mm_texts"))] = None,
    cfg_scale: Annotated[float | None, typer.Option(help=_H("cfg_scale"))] = None,
    sampling_steps: Annotated[int | None, typer.Option(help=_H("sampling_steps"))] = None,
    temperature: Annotated[float | None, typer.Option(help=_H("temperature"))] = None,
    order: Annotated[str | None, typer.Option(help=_H("order"))] = None,
    threads: Annotated[int | None, typer.Option(help=_H("threads"))] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """R-precision, FID, MM-Dist, Diversity, MultiModality (95% intervals), per family, the
    generalization set, and an optional MP4 gallery."""
    from pydantic import ValidationError

    import train.language.config  # noqa: F401  (registers the presets)
    from rgd.config import preset as get_preset
    from train.language.data import DataError
    from train.language.generation_eval import markdown, run_eval_generation
    from train.language.models import ModelFileError

    over = {"generator": generator, "evaluator": evaluator, "replications": replications,
            "render": render, "data": data, "split": split, "out": out, "seed": seed,
            "max_items": max_items, "mm_texts": mm_texts, "cfg_scale": cfg_scale,
            "sampling_steps": sampling_steps, "temperature": temperature, "order": order,
            "threads": threads}  # fmt: skip
    try:
        cfg = get_preset(
            "eval.generation", preset, **{k: v for k, v in over.items() if v is not None}
        )
    except (KeyError, ValidationError) as e:
        fail(f"invalid options: {e}")
    try:
        if quiet:
            res = run_eval_generation(cfg)
        else:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            with Progress("[bold]replications", BarColumn(), MofNCompleteColumn(),
                          TimeRemainingColumn()) as bar:  # fmt: skip
                task = bar.add_task("", total=cfg.replications)
                res = run_eval_generation(cfg, progress=lambda i, n: bar.update(task, completed=i))
    except (DataError, ModelFileError) as e:
        fail(str(e))
    typer.echo(markdown(res))
    typer.echo(f"goals: {res['goals']}")
    typer.echo(f"written: {res['out_dir']}/generation_eval.json and generation_eval.md")
