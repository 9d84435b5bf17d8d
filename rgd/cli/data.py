"""``rgd data``: build rgd-synth, import HumanML3D / MotionMillion / BVH data, show a clip.

A thin layer over ``train.data.build`` (``run_data_build``, ``run_data_import``,
``run_data_show``); option help comes from the config field descriptions.
"""

from __future__ import annotations

import os
from typing import Annotated

import typer

from rgd.cli.app import app, fail, options
from sim.retarget.config import RetargetConfig
from train.data.build import DataBuildConfig, DataImportConfig, DataShowConfig
from train.retarget.config import ProcessConfig

data_app = typer.Typer(
    help="Motion data: build rgd-synth, import datasets, retarget to the G1, show clips.",
    no_args_is_help=True,
)
import_app = typer.Typer(
    help="Convert a user's motion data, retarget it to the G1 and filter it.",
    no_args_is_help=True,
)
app.add_typer(data_app, name="data")
data_app.add_typer(import_app, name="import")

_B, _I, _P, _S = (
    DataBuildConfig.help,
    DataImportConfig.help,
    ProcessConfig.help,
    DataShowConfig.help,
)
WorkersOpt = Annotated[int, typer.Option(help=_P("workers"))]
SettingOpt = Annotated[str, typer.Option(help=_P("setting"))]
BalanceOpt = Annotated[str | None, typer.Option(help=RetargetConfig.help("balance"))]
MaxOpt = Annotated[int | None, typer.Option(help=_P("max_clips"))]
QuietOpt = Annotated[bool, typer.Option("--quiet", help="No progress bars.")]


class RichProgress:
    """``(stage, done, total)`` callbacks as rich progress bars, one per stage."""

    def __init__(self) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        self.bars = Progress(
            "[bold]{task.description}", BarColumn(), MofNCompleteColumn(), TimeRemainingColumn()
        )
        self.tasks: dict[str, int] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage not in self.tasks:
            self.tasks[stage] = self.bars.add_task(stage, total=total)
        self.bars.update(self.tasks[stage], completed=done, total=total)

    def __enter__(self) -> RichProgress:
        self.bars.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bars.stop()


def _process(
    base: ProcessConfig, workers: int, setting: str, max_clips: int | None, balance: str | None
):
    fields = base.model_dump()
    if balance is not None:
        fields["retarget"] = {**fields["retarget"], "balance": balance}
    return ProcessConfig.model_validate(
        {**fields, "workers": workers, "setting": setting, "max_clips": max_clips}
    )


def _summary(card: dict, out: str) -> None:
    n = card["counts"]
    d = card["durations_s"].get("total", 0.0)
    typer.echo(
        f"rgd data: {n['kept']} of {n['clips']} clips kept ({d / 3600:.2f} h of G1 motion); "
        f"{n['rejected_convert'] + n['rejected_input']} rejected as input, "
        f"{n['retarget_failed']} failed to retarget, "
        f"{n['dropped_unstable']} dropped as unstable; card: {out}/CARD.md"
    )


def _run(fn, cfg, quiet: bool) -> dict:
    from pydantic import ValidationError

    try:
        if quiet:
            return fn(cfg)
        with RichProgress() as bars:
            return fn(cfg, progress=bars)
    except (FileNotFoundError, ValueError, ValidationError) as e:
        fail(str(e))
    raise AssertionError  # unreachable: fail() exits


@data_app.command("build")
def build_cmd(
    preset: Annotated[str, typer.Option(help="Preset: quick or default.")] = "default",
    out: Annotated[str | None, typer.Option(help=_B("out"))] = None,
    seed: Annotated[int | None, typer.Option(help=_B("seed"))] = None,
    workers: WorkersOpt = 2,
    setting: SettingOpt = "fast",
    balance: BalanceOpt = None,
    max_clips: MaxOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Build rgd-synth (HumanML3D format), retarget every clip to the G1, filter, write a card."""
    from pydantic import ValidationError

    from rgd.config import preset as get_preset
    from train.data.build import run_data_build

    try:
        base = get_preset("data", preset)
        cfg = DataBuildConfig.model_validate({
            **base.model_dump(), "out": out or base.out, "seed": seed,
            "process": _process(base.process, workers, setting, max_clips, balance).model_dump(),
        })  # fmt: skip
    except (KeyError, ValidationError) as e:
        fail(f"invalid build options: {e}")
    _summary(_run(run_data_build, cfg, quiet), cfg.out)


def _import(kind, source, out, workers, setting, max_clips, quiet, balance=None, **kw):
    from pydantic import ValidationError

    from train.data.build import run_data_import

    try:
        cfg = DataImportConfig(
            kind=kind, source=source, out=out or f"data/import-{kind}",
            process=_process(ProcessConfig(), workers, setting, max_clips, balance), **kw,
        )  # fmt: skip
    except ValidationError as e:
        fail(f"invalid import options: {e}")
    _summary(_run(run_data_import, cfg, quiet), cfg.out)


OutOpt = Annotated[str | None, typer.Option(help=_I("out") + " (default: data/import-KIND)")]


@import_app.command("humanml3d")
def import_humanml3d(
    path: Annotated[str, typer.Argument(help="A HumanML3D folder (new_joint_vecs/, texts/ ...).")],
    out: OutOpt = None,
    workers: WorkersOpt = 2,
    setting: SettingOpt = "fast",
    balance: BalanceOpt = None,
    max_clips: MaxOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Retarget and filter a HumanML3D copy (read in place, never modified)."""
    _import("humanml3d", path, out, workers, setting, max_clips, quiet, balance)


@import_app.command("motionmillion")
def import_motionmillion(
    path: Annotated[str, typer.Argument(help="A MotionMillion folder (272-value features).")],
    out: OutOpt = None,
    workers: WorkersOpt = 2,
    setting: SettingOpt = "fast",
    balance: BalanceOpt = None,
    max_clips: MaxOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Convert MotionMillion to HumanML3D format, then retarget and filter it."""
    _import("motionmillion", path, out, workers, setting, max_clips, quiet, balance)


@import_app.command("bvh")
def import_bvh(
    path: Annotated[str, typer.Argument(help="A folder of .bvh files.")],
    labels: Annotated[str | None, typer.Option(help=_I("labels"))] = None,
    mapping: Annotated[str | None, typer.Option(help=_I("mapping"))] = None,
    out: OutOpt = None,
    workers: WorkersOpt = 2,
    setting: SettingOpt = "fast",
    balance: BalanceOpt = None,
    max_clips: MaxOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Import BVH motion capture (to HumanML3D format), then retarget and filter it."""
    _import(
        "bvh", path, out, workers, setting, max_clips, quiet, balance, labels=labels,
        mapping=mapping,
    )  # fmt: skip


@data_app.command("show")
def show_cmd(
    clip: Annotated[str, typer.Argument(help=_S("clip"))],
    out: Annotated[str, typer.Option(help=_S("out"))] = "clip.mp4",
    data: Annotated[str | None, typer.Option(help=_S("data"))] = None,
    human: Annotated[str | None, typer.Option(help=_S("human"))] = None,
    setting: Annotated[str, typer.Option(help=_S("setting"))] = "fast",
    fps: Annotated[float, typer.Option(help=_S("fps"))] = 25.0,
    width: Annotated[int, typer.Option(help=_S("width"))] = 960,
    height: Annotated[int, typer.Option(help=_S("height"))] = 544,
) -> None:
    """Render the human skeleton and the retargeted G1 side by side to an MP4."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
    cfg = options(DataShowConfig, "show", clip=clip, out=out, data=data, human=human,
                  setting=setting, fps=fps, width=width, height=height)  # fmt: skip
    from train.data.build import run_data_show

    try:
        path = run_data_show(cfg)
    except (FileNotFoundError, ValueError) as e:
        fail(str(e))
    typer.echo(f"rgd data show: wrote {path}")
