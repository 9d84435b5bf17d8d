"""The root typer app and small helpers shared by command modules."""

from __future__ import annotations

from typing import TypeVar

import typer

T = TypeVar("T")

app = typer.Typer(
    name="rgd",
    help="Language-driven whole-body control for the Unitree G1 (sim, daemon, training).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)


@app.callback()
def _root() -> None:
    """rgd: text -> motion latent -> diffusion student -> G1 joint targets, over LCM."""


def fail(msg: str, code: int = 2) -> None:
    """Print a one-line error and exit (code 2: bad input)."""
    typer.echo(f"rgd: {msg}", err=True)
    raise typer.Exit(code)


def options(cls: type[T], what: str, **fields) -> T:
    """``cls(**fields)``, or a clear error naming the bad field (exit 2): options out of
    their range are bad input, not a traceback."""
    from pydantic import ValidationError

    try:
        return cls(**fields)
    except ValidationError as e:
        fail(f"invalid {what} options: {e}")
