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


SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override one config field, KEY=VALUE with a dotted KEY and a JSON VALUE (a bare "
        "word is a string), e.g. --set env.termination.start_m=0.5 (repeat; the run's "
        "config.json records the result).",
    ),
]


class SetError(ValueError):
    """A ``--set`` item that is not KEY=VALUE or names no field."""


def apply_sets(fields: dict, items: list[str] | None) -> dict:
    """``fields`` (a config's ``model_dump``) with each ``--set KEY=VALUE`` applied; unknown
    leaf names are left for the config's ``extra="forbid"`` to refuse, unknown sections here."""
    import json

    out = json.loads(json.dumps(fields))
    for item in items or ():
        key, eq, text = item.partition("=")
        if not eq or not key:
            raise SetError(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        node, *path = out, *key.split(".")
        for part in path[:-1]:
            if not isinstance(node.get(part), dict):
                raise SetError(f"--set {item!r}: {part!r} is not a config section")
            node = node[part]
        node[path[-1]] = value
    return out
