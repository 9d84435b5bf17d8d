"""``rgd train student``: DAgger from a trained teacher, then the artifact; a thin layer over
``train.student.runner.run_train_student``."""

from __future__ import annotations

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
from train.student.config import StudentTrainConfig

_H = StudentTrainConfig.help


def _headline(row: dict) -> str:
    return (
        f"loss {num(row, 'loss/train', '.4f')} probe {num(row, 'loss/probe_action_mse', '.4f')} "
        f"beta {num(row, 'beta', '.2f')} fail {num(row, 'episode/fail_rate', '.2f')} "
        f"{num(row, 'perf/env_steps_per_s', '.0f')} env steps/s"
    )


def kept_mismatch(saved: StudentTrainConfig, fields: dict) -> str | None:
    """Why a resumed run cannot take the ``--kind`` or ``--family-teacher`` given: its
    network and its labelling teachers are the saved run's."""
    kept = {"kind": saved.net.kind, "family_teachers": saved.family_teachers}
    for k, old in kept.items():
        new = fields.get(k)
        if new is not None and new != old:
            return f"the run was trained with {k}={old!r}, not {new!r} (leave it out)"
    return None


def family_teacher_fields(items: list[str] | None) -> dict:
    """``--family-teacher walk_forward,march=FILE`` (repeatable) as ``family_teachers``."""
    from train.data.heldout import parse_families

    if not items:
        return {}
    out: dict[str, str] = {}
    for item in items:
        fams, sep, path = item.partition("=")
        path = path.strip()
        if not sep or not fams.strip() or not path:
            fail(f"--family-teacher {item!r}: give FAMILY[,FAMILY...]=TEACHER_FILE")
        for f in parse_families(fams):
            if out.setdefault(f, path) != path:
                fail(f"--family-teacher: {f} is given two teachers ({out[f]}, {path})")
    return {"family_teachers": out}


def _config(
    preset: str, out: Path | None, resume: bool, fields: dict, sets: list[str] | None = None
) -> StudentTrainConfig:
    from pydantic import ValidationError

    from rgd.config import preset as get_preset

    saved = out / "config.json" if out is not None else None
    try:
        if resume and saved is not None and saved.is_file():
            # the run's own config; only the paths and the iteration count may change
            if sets:
                fail(f"cannot resume {out} with --set: a resumed run keeps its config")
            cfg = StudentTrainConfig.load(saved)
            why = resume_mismatch(cfg.model_dump(), fields) or kept_mismatch(cfg, fields)
            if why:
                fail(f"cannot resume {out}: {why}")
            keep = {k: v for k, v in fields.items()
                    if k in ("teacher", "data", "autoencoder", "iterations")}  # fmt: skip
            # the folder resumed is the one written to, even if it was copied or moved
            return StudentTrainConfig.model_validate({**cfg.model_dump(), **keep, "out": str(out)})
        missing = [f"--{k}" for k in ("teacher", "data") if k not in fields]
        if missing:
            fail(f"missing {' and '.join(missing)}: a new run needs them "
                 "(a --resume of a run with RUN/config.json reads them from it)")  # fmt: skip
        base = get_preset("train.student", preset)
        net = fields.pop("kind", None)
        merged = {**base.model_dump(), **fields}
        if net is not None:
            merged["net"] = {**merged["net"], "kind": net}
        if out is not None:
            merged["out"] = str(out)
        return StudentTrainConfig.model_validate(apply_sets(merged, sets))
    except (KeyError, ValidationError, SetError) as e:
        fail(f"invalid student options: {e}")


@train_app.command("student")
def student_cmd(
    teacher: Annotated[
        str | None, typer.Option(help=_H("teacher") + " Required unless --resume.")
    ] = None,
    data: Annotated[
        str | None, typer.Option(help=_H("data") + " Required unless --resume.")
    ] = None,
    autoencoder: Annotated[str | None, typer.Option(help=_H("autoencoder"))] = None,
    generator: Annotated[str | None, typer.Option(help=_H("generator"))] = None,
    kind: Annotated[
        str | None,
        typer.Option(
            help="Student: diffusion (the default), mlp or explicit (reference-conditioned); "
            "with --resume, the run's own (another is refused)."
        ),
    ] = None,
    latents: Annotated[str | None, typer.Option(help=_H("latents"))] = None,
    preset: Annotated[str, typer.Option(help="Preset: quick, default or paper.")] = "default",
    out: Annotated[Path | None, typer.Option(help=_H("out"))] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the run in --out from its checkpoint.")
    ] = False,
    iterations: Annotated[int | None, typer.Option(help=_H("iterations"))] = None,
    num_envs: Annotated[int | None, typer.Option(help=_H("num_envs"))] = None,
    max_clips: Annotated[int | None, typer.Option(help=_H("max_clips"))] = None,
    seed: Annotated[int | None, typer.Option(help=_H("seed"))] = None,
    exclude_families: ExcludeOpt = None,
    family_teacher: Annotated[
        list[str] | None,
        typer.Option(
            help="FAMILY[,FAMILY...]=TEACHER_FILE: that teacher labels the states of those "
            "families' clips, --teacher the rest (repeat for more groups; "
            "family_teachers)."
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    set_: SetOpt = None,
) -> None:
    """Train the deployable student by DAgger from the teacher and export RUN/artifact."""
    import train.student.config  # noqa: F401  (registers the presets)
    from policies.export import ExportError
    from sim.g1_motion import MotionFileError
    from train.language.models import ModelFileError
    from train.student.latents import LatentError
    from train.student.runner import TrainingStopped, run_train_student
    from train.student.teachers import TeacherMismatch

    fields = {"teacher": teacher, "data": data, "autoencoder": autoencoder,
              "generator": generator, "kind": kind, "latents": latents,
              "iterations": iterations, "num_envs": num_envs, "max_clips": max_clips,
              "seed": seed}  # fmt: skip
    if generator is not None and latents is None:  # both sources where there are two
        fields["latents"] = "both" if autoencoder is not None else "generate"
    fields = {
        **{k: v for k, v in fields.items() if v is not None},
        **exclude_fields(exclude_families),
        **family_teacher_fields(family_teacher),
    }
    cfg = _config(preset, out, resume, fields, set_)
    try:
        if quiet:
            res = run_train_student(cfg, resume=resume)
        else:
            with IterationBar("student", _headline) as bar:
                res = run_train_student(cfg, resume=resume, progress=bar)
    except (FileNotFoundError, MotionFileError, ModelFileError, LatentError, ExportError,
            TeacherMismatch) as e:  # fmt: skip
        fail(str(e))
    except TrainingStopped as e:
        fail(str(e), code=3)
    first, last = res["first"], res["last"]
    typer.echo(
        f"rgd train student: {res['status']} at iteration {res['iteration']}: {_headline(last)}"
        f" (probe action MSE {num(first, 'loss/probe_action_mse_initial', '.4f')} untrained); "
        f"run: {res['run_dir']}; artifact: {res['artifact']}"
    )
    if res["changed_sources"] and res["artifact"]:
        typer.echo(
            f"note: policies/ changed during training ({', '.join(res['changed_sources'])}): "
            "the artifact was exported in a fresh process, from the code now on disk"
        )


@train_app.command("export-student")
def export_student_cmd(
    run: Annotated[str, typer.Option(help="Student run folder (its student.pt).")],
    generator: Annotated[
        str | None,
        typer.Option(help="Generator run to ship with it (default: the run's own --generator)."),
    ] = None,
    out: Annotated[str | None, typer.Option(help="Artifact folder (default: RUN/artifact).")]
    = None,
    name: Annotated[str | None, typer.Option(help="Artifact name (manifest.name).")] = None,
    tracking: Annotated[
        list[str] | None,
        typer.Option(help="`rgd eval tracking --json` result of this student, written into "
                     "manifest.metrics (repeat: in-process, through LCM)."),
    ] = None,
) -> None:  # fmt: skip
    """Export a trained student (and a trained generator on its autoencoder) as an artifact."""
    from policies.export import ExportError
    from train.language.models import ModelFileError
    from train.student.export import export_student

    try:
        p = export_student(run, out=out, name=name, generator=generator, tracking=tracking or ())
    except (FileNotFoundError, ModelFileError, ExportError) as e:
        fail(str(e))
    typer.echo(f"artifact: {p}")
