"""Which artifacts the stack tools (``rgd demo``, ``rgd soak``, ``rgd latency``) run, and
whether the robot hangs on the sim's gantry.

They exercise the whole stack, so they must run on a fresh install too, where no trained
``artifacts/default`` exists yet: then they say so and use untrained placeholder artifacts
(``rgd export --random``, written once to ``artifacts/random``). An untrained student cannot
hold the robot up, so, unless told otherwise (``--no-gantry``), the robot hangs on the
gantry, as one would test an untrained controller on a real G1. Both are announced, never
silent. ``rgd serve`` does not use this: it runs exactly the artifacts it is given.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

DEFAULT_ARTIFACTS = "artifacts/default"
PLACEHOLDER_ARTIFACTS = "artifacts/random"


def resolve_tool_artifacts(
    artifacts: str, gantry: bool | None, echo: Callable[[str], object] = print
) -> tuple[str, bool]:
    """(artifact directory, gantry) for a stack tool; ``gantry=None`` means decide from the
    artifact (on the gantry iff its student is an untrained placeholder)."""
    from policies.manifest import ArtifactError, read_manifest, untrained_parts

    path = artifacts
    if artifacts == DEFAULT_ARTIFACTS and not Path(artifacts).exists():
        path = _placeholder(echo)
    try:
        untrained = untrained_parts(read_manifest(Path(path)))
    except ArtifactError:
        return path, bool(gantry)  # loading reports what is wrong, with the field
    if gantry is None:
        gantry = "student" in untrained
        if gantry:
            echo(
                f"the student of {path} is untrained (placeholder weights) and cannot hold "
                "the robot up: hanging it on the sim's gantry (--no-gantry to stand it)"
            )
    return path, gantry


def _placeholder(echo: Callable[[str], object]) -> str:
    echo(
        f"WARNING: no trained artifacts at {DEFAULT_ARTIFACTS} (README, 'Training' makes "
        f"them); running untrained placeholder artifacts from {PLACEHOLDER_ARTIFACTS}: the "
        "stack runs end to end, the motion is not what the prompt asks for"
    )
    if not (Path(PLACEHOLDER_ARTIFACTS) / "manifest.json").exists():
        from policies.export import export_random

        export_random(PLACEHOLDER_ARTIFACTS)
        echo(f"wrote {PLACEHOLDER_ARTIFACTS} (rgd export --random --out {PLACEHOLDER_ARTIFACTS})")
    return PLACEHOLDER_ARTIFACTS


def stack_args(gantry: bool, rt_priority: int | None = None) -> dict[str, tuple[str, ...]]:
    """``DaemonProcess`` keyword arguments for a stack tool's sim and daemon: the gantry, and
    SCHED_FIFO for both loops as a robot runs them."""
    sim: tuple[str, ...] = ("--gantry",) if gantry else ()
    serve: tuple[str, ...] = ()
    if rt_priority is not None:
        sim += (f"--rt-priority={rt_priority}",)
        serve = ("--rt-priority", str(rt_priority))
    return {"sim_args": sim, "extra": serve}
