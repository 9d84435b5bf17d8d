"""The ``rgd eval`` command group, shared by the evaluation command modules.

Import ``eval_app`` from here and add commands to it (``rgd eval generation``, ...).
"""

from __future__ import annotations

import typer

from rgd.cli.app import app

eval_app = typer.Typer(help="Evaluate trained networks.", no_args_is_help=True)
app.add_typer(eval_app, name="eval")
