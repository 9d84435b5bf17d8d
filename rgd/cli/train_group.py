"""The ``rgd train`` command group, shared by the training command modules.

Import ``train_app`` from here and add commands to it (``rgd train teacher``, ``rgd train
student``, ...). The group is registered on the root app once; if another module registered a
``train`` group first, its typer is reused so every ``train`` command lands in one group.
"""

from __future__ import annotations

from typing import Annotated

import typer

from rgd.cli.app import app


def _train_group() -> typer.Typer:
    for g in app.registered_groups:
        if g.name == "train" and g.typer_instance is not None:
            return g.typer_instance
    group = typer.Typer(help="Train the policies (teacher, student, ...).", no_args_is_help=True)
    app.add_typer(group, name="train")
    return group


train_app = _train_group()

ExcludeOpt = Annotated[
    str | None,
    typer.Option(
        "--exclude-families",
        help="Comma-separated motion families left out of training (held-out "
        "generalization): dropped from the training splits, kept in the test split.",
    ),
]


def exclude_fields(text: str | None) -> dict:
    """``--exclude-families a,b`` as config fields (none when the option is not given)."""
    from train.data.heldout import parse_families

    return {"exclude_families": parse_families(text)} if text is not None else {}


def resume_mismatch(saved: dict, fields: dict) -> str | None:
    """Why a ``--resume`` cannot take ``fields`` that differ from the saved run's config."""
    k = "exclude_families"
    if k not in fields or tuple(fields[k]) == tuple(saved.get(k, ())):
        return None
    return f"the run was trained with {k}={list(saved.get(k, ()))}, not {list(fields[k])}"
