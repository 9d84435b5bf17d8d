"""``rgd train autoencoder | generator | evaluator | all-language | export-language``.

A thin typer layer over ``train.language`` (``run_train_autoencoder``, ...); option help comes
from the config field descriptions. Under ``torchrun --nproc-per-node N -m rgd.cli train ...``
the same commands train with DistributedDataParallel (gloo on CPU, nccl on GPU).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from rgd.cli.app import fail
from rgd.cli.train_group import ExcludeOpt, SetOpt, apply_sets, exclude_fields, train_app
from train.language.config import (
    AllLanguageConfig,
    AutoencoderTrainConfig,
    EvaluatorTrainConfig,
    GeneratorTrainConfig,
    TrainCommon,
)

_H = TrainCommon.help
DataOpt = Annotated[str | None, typer.Option(help=_H("data"))]
PresetOpt = Annotated[
    str | None,
    typer.Option(help="Preset: quick, default or paper (default: default; with --resume: the "
                 "run's saved config)."),
]  # fmt: skip
OutOpt = Annotated[str | None, typer.Option(help="Run folder (default: the preset's).")]
ResumeOpt = Annotated[
    bool, typer.Option("--resume", help="Continue the run in --out from its latest checkpoint.")
]
SeedOpt = Annotated[int | None, typer.Option(help=_H("seed"))]
StepsOpt = Annotated[int | None, typer.Option(help=_H("steps"))]
BatchOpt = Annotated[int | None, typer.Option(help=_H("batch_size"))]
LrOpt = Annotated[float | None, typer.Option(help=_H("lr"))]
ThreadsOpt = Annotated[int | None, typer.Option(help=_H("threads"))]
DeviceOpt = Annotated[str | None, typer.Option(help=_H("device"))]
QuietOpt = Annotated[bool, typer.Option("--quiet", help="No progress bar.")]


class Bar:
    """A rich progress bar per stage: step, loss, throughput."""

    def __init__(self) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        self.bars = Progress("[bold]{task.fields[stage]}", BarColumn(), MofNCompleteColumn(),
                             TimeRemainingColumn(), "{task.description}")  # fmt: skip
        self.tasks: dict[str, Any] = {}

    def stage(self, name: str):
        def update(step: int, total: int, row: dict | None = None) -> None:
            if name not in self.tasks:
                self.tasks[name] = self.bars.add_task("", total=total, stage=name)
            desc = ""
            if row:
                desc = (f"loss {row.get('train/loss', float('nan')):.4f}  "
                        f"{row.get('perf/train_samples_per_s', 0):.0f} samples/s")  # fmt: skip
            self.bars.update(self.tasks[name], completed=step, total=total, description=desc)

        return update

    def __enter__(self) -> Bar:
        self.bars.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bars.stop()


def build_config(
    cls, kind: str, preset: str | None, out: str | None, resume: bool, over: dict,
    sets: list[str] | None = None,
):  # fmt: skip
    """Preset (or, resuming without --preset, the run's saved config) plus the options, then
    the ``--set`` overrides."""
    from pydantic import ValidationError

    import train.language.config  # noqa: F401  (registers the presets)
    from rgd.config import preset as get_preset

    over = {k: v for k, v in over.items() if v is not None}
    try:
        saved = Path(out) / "config.json" if out else None
        if resume and preset is None and saved is not None and saved.is_file():
            base = cls.load(saved)
        else:
            base = get_preset(kind, preset or "default")
        fields = apply_sets({**base.model_dump(), **over}, sets)
        if out is not None:
            fields["out"] = out
        return cls.model_validate(fields)
    except (KeyError, ValidationError, ValueError) as e:  # SetError is a ValueError
        fail(f"invalid {kind} options: {e}")


def run_with_bar(fn, cfg, resume: bool, quiet: bool) -> dict:
    """Run a trainer, turning bad input into one-line errors (exit 2; 3: training stopped)."""
    from train.language.checkpoint import ConfigMismatch
    from train.language.data import DataError
    from train.language.loop import TrainingStopped
    from train.language.models import ModelFileError

    try:
        if quiet:
            return fn(cfg, resume=resume)
        with Bar() as bar:
            return fn(cfg, resume=resume, progress=bar.stage(cfg.out))
    except (DataError, ConfigMismatch, ModelFileError, FileExistsError) as e:
        fail(str(e))
    except TrainingStopped as e:
        fail(str(e), code=3)
    raise AssertionError  # unreachable: fail() exits


def report(res: dict) -> None:
    """One summary line (rank 0 only under torchrun)."""
    import os

    if int(os.environ.get("RANK", "0")) != 0:
        return
    last = res.get("last") or {}
    val = {k: round(v, 4) for k, v in (res.get("val") or {}).items() if k.startswith("val/")}
    typer.echo(
        f"rgd train {res['kind']}: {res['status']} at step {res['step']}; loss "
        f"{last.get('train/loss', float('nan')):.4f}, "
        f"{last.get('perf/train_samples_per_s', 0):.0f} samples/s; val {val}; "
        f"run: {res['run_dir']}"
    )


def _common(data, seed, steps, batch_size, lr, threads, device, exclude) -> dict:
    return {"data": data, "seed": seed, "steps": steps, "batch_size": batch_size, "lr": lr,
            "threads": threads, "device": device, **exclude_fields(exclude)}  # fmt: skip


@train_app.command("autoencoder")
def autoencoder_cmd(
    data: DataOpt = None, preset: PresetOpt = None, out: OutOpt = None, resume: ResumeOpt = False,
    seed: SeedOpt = None, steps: StepsOpt = None, batch_size: BatchOpt = None, lr: LrOpt = None,
    threads: ThreadsOpt = None, device: DeviceOpt = None, quiet: QuietOpt = False,
    exclude_families: ExcludeOpt = None, set_: SetOpt = None,
) -> None:  # fmt: skip
    """Train the causal motion autoencoder (20 fps features -> 5 Hz 64-d latents)."""
    from train.language.autoencoder import run_train_autoencoder

    over = _common(data, seed, steps, batch_size, lr, threads, device, exclude_families)
    cfg = build_config(AutoencoderTrainConfig, "train.autoencoder", preset, out, resume, over, set_)
    report(run_with_bar(run_train_autoencoder, cfg, resume, quiet))


@train_app.command("generator")
def generator_cmd(
    autoencoder: Annotated[
        str | None, typer.Option(help=GeneratorTrainConfig.help("autoencoder"))
    ] = None,
    data: DataOpt = None, preset: PresetOpt = None, out: OutOpt = None, resume: ResumeOpt = False,
    seed: SeedOpt = None, steps: StepsOpt = None, batch_size: BatchOpt = None, lr: LrOpt = None,
    threads: ThreadsOpt = None, device: DeviceOpt = None, quiet: QuietOpt = False,
    exclude_families: ExcludeOpt = None, set_: SetOpt = None,
) -> None:  # fmt: skip
    """Train the masked-autoregressive text->latent generator on a trained AE's latents."""
    from train.language.generator import run_train_generator

    over = _common(data, seed, steps, batch_size, lr, threads, device, exclude_families) | {
        "autoencoder": autoencoder
    }
    cfg = build_config(GeneratorTrainConfig, "train.generator", preset, out, resume, over, set_)
    report(run_with_bar(run_train_generator, cfg, resume, quiet))


@train_app.command("evaluator")
def evaluator_cmd(
    data: DataOpt = None, preset: PresetOpt = None, out: OutOpt = None, resume: ResumeOpt = False,
    seed: SeedOpt = None, steps: StepsOpt = None, batch_size: BatchOpt = None, lr: LrOpt = None,
    threads: ThreadsOpt = None, device: DeviceOpt = None, quiet: QuietOpt = False,
    exclude_families: ExcludeOpt = None, set_: SetOpt = None,
) -> None:  # fmt: skip
    """Train the contrastive text-motion evaluator used by `rgd eval generation`."""
    from train.language.evaluator import run_train_evaluator

    over = _common(data, seed, steps, batch_size, lr, threads, device, exclude_families)
    cfg = build_config(EvaluatorTrainConfig, "train.evaluator", preset, out, resume, over, set_)
    report(run_with_bar(run_train_evaluator, cfg, resume, quiet))


@train_app.command("all-language")
def all_language_cmd(
    preset: Annotated[str, typer.Option(help="Preset of every stage: quick, default or paper.")]
    = "default",
    data: DataOpt = None,
    out: Annotated[str, typer.Option(help=AllLanguageConfig.help("out"))] = "runs/language",
    resume: ResumeOpt = False,
    seed: Annotated[int, typer.Option(help=AllLanguageConfig.help("seed"))] = 0,
    replications: Annotated[
        int | None, typer.Option(help=AllLanguageConfig.help("replications"))
    ] = None,
    render: Annotated[int, typer.Option(help=AllLanguageConfig.help("render"))] = 0,
    threads: ThreadsOpt = None,
    quiet: QuietOpt = False,
    exclude_families: Annotated[str | None, typer.Option(
        "--exclude-families",
        help=AllLanguageConfig.help("exclude_families") + " Comma-separated.",
    )] = None,
) -> None:  # fmt: skip
    """Chain autoencoder -> generator -> evaluator -> `eval generation` -> artifact."""
    from pydantic import ValidationError

    from train.language.checkpoint import ConfigMismatch
    from train.language.data import DataError
    from train.language.loop import TrainingStopped
    from train.language.models import ModelFileError
    from train.language.pipeline import run_all_language

    try:
        cfg = AllLanguageConfig(
            preset=preset, data=data, out=out, seed=seed, replications=replications,
            render=render, threads=threads or 1, **exclude_fields(exclude_families),
        )  # fmt: skip
    except ValidationError as e:
        fail(f"invalid options: {e}")
    try:
        if quiet:
            res = run_all_language(cfg, resume=resume)
        else:
            with Bar() as bar:
                res = run_all_language(cfg, resume=resume, progress=bar.stage)
    except (DataError, ConfigMismatch, ModelFileError, FileExistsError) as e:
        fail(str(e))
    except TrainingStopped as e:
        fail(str(e), code=3)
    for k in ("autoencoder", "generator", "evaluator"):
        report(res[k])
    if "eval" in res:
        typer.echo(f"rgd eval generation: {res['eval']['out_dir']}; goals {res['eval']['goals']}")
        typer.echo(f"artifact: {res['artifact']}")


@train_app.command("export-language")
def export_language_cmd(
    generator: Annotated[str, typer.Option(help="Generator run folder.")],
    out: Annotated[str, typer.Option(help="Artifact folder to write.")],
    name: Annotated[str | None, typer.Option(help="Artifact name (default: folder name).")]
    = None,
    eval_json: Annotated[
        str | None, typer.Option(help="generation_eval.json (default: GENERATOR/eval/).")
    ] = None,
    evaluator: Annotated[str | None, typer.Option(help="Evaluator run (recorded).")] = None,
    student_preset: Annotated[
        str, typer.Option(help="Size of the untrained placeholder student.")
    ] = "default",
    cfg_scale: Annotated[
        float | None, typer.Option(min=0.0, help="Guidance to sample at (default: the run's).")
    ] = None,
) -> None:  # fmt: skip
    """Export a trained generator (+ its AE decoder) as an artifact, metrics in the manifest."""
    from policies.export import ExportError
    from train.language.export import run_export_language
    from train.language.models import ModelFileError

    try:
        p = run_export_language(generator, out, name=name, eval_json=eval_json,
                                student_preset=student_preset, evaluator_run=evaluator,
                                cfg_scale=cfg_scale)  # fmt: skip
    except (ModelFileError, ExportError) as e:
        fail(str(e))
    typer.echo(f"artifact: {p} (student: untrained placeholder)")
