"""The ``rgd`` command line: a thin typer layer over ``run_<verb>(cfg)`` functions.

Every module in this package registers its commands on ``rgd.cli.app.app``. ``main`` imports
only the module that provides the command being run (``ONLY``), so the robot-side commands
(``rgd serve``, ``rgd sim``, the clients) never import training code; ``rgd --help`` and
anything not listed imports every module. Command modules keep heavy imports (torch, mujoco)
inside the command functions so the CLI starts fast.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

from rgd.cli.app import app

# command -> the module that provides it (robot-side commands must stay free of train/)
ONLY = {
    "sim": "sim",
    "netem": "sim",
    "serve": "serve",
    "prompt": "serve",
    "status": "serve",
    "estop": "serve",
    "reset": "serve",
    "stop": "serve",
    "demo": "tools",
    "latency": "tools",
    "replay": "tools",
    "soak": "tools",
    "spy": "tools",
}


def command_modules() -> list[str]:
    return sorted(
        m.name for m in pkgutil.iter_modules(__path__) if m.name not in ("app", "__main__")
    )


def load_commands(argv: list[str] | None = None) -> None:
    """Register the commands needed for ``argv`` (all of them when in doubt)."""
    args = [a for a in (argv if argv is not None else sys.argv[1:]) if not a.startswith("-")]
    wanted = [ONLY[args[0]]] if args and args[0] in ONLY else command_modules()
    for name in wanted:
        importlib.import_module(f"{__name__}.{name}")


def main() -> None:
    from rgd.protocol import LcmUrlError

    load_commands()
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
    except LcmUrlError as e:  # any command's --lcm-url / --robot-url: bad input, one line
        print(f"rgd: {e}", file=sys.stderr)
        sys.exit(2)


__all__ = ["app", "load_commands", "main"]
