"""The ``rgd`` command line: a thin typer layer over ``run_<verb>(cfg)`` functions.

Every module in this package registers its commands on ``rgd.cli.app.app``; they are
discovered here, so adding a command family is adding a module. Command modules keep heavy
imports (torch, mujoco) inside the command functions so ``rgd --help`` stays fast.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

from rgd.cli.app import app

for _m in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    if _m.name not in ("app", "__main__"):
        importlib.import_module(f"{__name__}.{_m.name}")


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)


__all__ = ["app", "main"]
