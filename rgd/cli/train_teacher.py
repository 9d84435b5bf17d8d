"""``rgd train teacher``: PPO teacher (MoE actor, CAS, termination curriculum, DR) on the
tracking environment; a thin layer over ``train.teacher.runner.run_train_teacher``.

Under ``torchrun --nproc-per-node 2 -m rgd.cli train teacher ...`` each rank runs its own
environments and gradients are all-reduced (gloo).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from rgd.cli.app import fail
from rgd.cli.progress import IterationBar, num
from rgd.cli.train_group import (
    ExcludeOpt,
    SetError,
    SetOpt,
    apply_sets,
    exclude_fields,
    resume_mismatch,
    train_app,
)
from train.teacher.config import TeacherTrainConfig

_H = TeacherTrainConfig.help


def _headline(row: dict) -> str:
    return (
        f"{row.get('stage', '')} return {num(row, 'episode/return')} "
        f"fail {num(row, 'episode/fail_rate')} thr {num(row, 'curriculum/threshold_m')} m "
        f"{num(row, 'perf/env_steps_per_s', '.0f')} env steps/s"
    )


def _config(
    data: Path | None,
    preset: str,
    out: Path | None,
    resume: bool,
    overrides: dict,
    sets: list[str] | None,
):
    from pydantic import ValidationError

    from rgd.config import preset as get_preset

    saved = out / "config.json" if out is not None else None
    try:
        if resume and saved is not None and saved.is_file():
            # the run's own config; only the data path and the stage lengths may change
            cfg = TeacherTrainConfig.load(saved)
            why = resume_mismatch(cfg.model_dump(), overrides)
            if sets:
                why = "--set changes a run's config; a resumed run keeps its own"
            if why:
                fail(f"cannot resume {out}: {why}")
            keep = {k: v for k, v in overrides.items() if k in ("stage1_iters", "stage2_iters")}
            # the folder resumed is the one written to, even if it was copied or moved
            return TeacherTrainConfig.model_validate(
                {**cfg.model_dump(), "data": str(data or cfg.data), **keep, "out": str(out)}
            )
        if data is None:
            fail("missing --data: a new run needs it (a --resume of a run with "
                 "RUN/config.json reads it from it)")  # fmt: skip
        base = get_preset("train.teacher", preset)
        fields = {**base.model_dump(), "data": str(data), **overrides}
        if out is not None:
            fields["out"] = str(out)
        return TeacherTrainConfig.model_validate(apply_sets(fields, sets))
    except (KeyError, ValidationError, SetError) as e:
        fail(f"invalid teacher options: {e}")


@train_app.command("teacher")
def teacher_cmd(
    data: Annotated[
        Path | None, typer.Option(help=_H("data") + " Required unless --resume.")
    ] = None,
    preset: Annotated[str, typer.Option(help="Preset: quick, default or paper.")] = "default",
    out: Annotated[Path | None, typer.Option(help=_H("out"))] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the run in --out from its checkpoint.")
    ] = False,
    seed: Annotated[int | None, typer.Option(help=_H("seed"))] = None,
    stage1_iters: Annotated[int | None, typer.Option(help=_H("stage1_iters"))] = None,
    stage2_iters: Annotated[int | None, typer.Option(help=_H("stage2_iters"))] = None,
    init_from: Annotated[str | None, typer.Option(help=_H("init_from"))] = None,
    exclude_families: ExcludeOpt = None,
    set_: SetOpt = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Train the privileged teacher: all clips, the error-based filter, the general teacher."""
    import train.teacher.config  # noqa: F401  (registers the presets)
    from sim.g1_motion import MotionFileError
    from train.teacher.runner import BEST_TEACHER, InitMismatch, TrainingStopped, run_train_teacher

    over = {"seed": seed, "stage1_iters": stage1_iters, "stage2_iters": stage2_iters,
            "init_from": init_from}  # fmt: skip
    over = {**{k: v for k, v in over.items() if v is not None}, **exclude_fields(exclude_families)}
    cfg = _config(data, preset, out, resume, over, set_)
    main_rank = os.environ.get("RANK", "0") == "0"  # under torchrun only rank 0 reports
    try:
        if quiet or not main_rank:
            res = run_train_teacher(cfg, resume=resume)
        else:
            with IterationBar("teacher", _headline, merge=True) as bar:
                res = run_train_teacher(cfg, resume=resume, progress=bar)
    except (FileNotFoundError, MotionFileError, InitMismatch) as e:
        fail(str(e))
    except TrainingStopped as e:
        fail(str(e), code=3)
    if not main_rank:
        return
    typer.echo(
        f"rgd train teacher: {res['status']} at iteration {res['iteration']}: "
        f"{_headline(res['last'])}; run: {res['run_dir']}"
    )
    if res["best"]:
        b = res["best"]
        typer.echo(
            f"best held-out success {b['summary']['success']:.2f} at iteration "
            f"{b['iteration']}: {Path(res['run_dir']) / BEST_TEACHER}"
        )
