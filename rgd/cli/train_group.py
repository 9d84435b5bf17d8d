"""The ``rgd train`` command group, shared by the training command modules.

Import ``train_app`` from here and add commands to it (``rgd train teacher``, ``rgd train
student``, ...). The group is registered on the root app once; if another module registered a
``train`` group first, its typer is reused so every ``train`` command lands in one group.
"""

from __future__ import annotations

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
