"""``rgd export``: write a deployable artifact (TorchScript student, generator, decoder and
manifest). Trained artifacts are written by training through
``policies.export.export_artifact``; ``--random`` writes an untrained one of a preset's sizes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from rgd.cli.app import app, fail


@app.command("export")
def export_cmd(
    out: Annotated[Path, typer.Option("--out", help="Artifact directory to write.")],
    random: Annotated[
        bool, typer.Option("--random", help="Untrained networks (seeded), for tests and latency.")
    ] = False,
    name: Annotated[str, typer.Option(help="Artifact name (manifest.name).")] = "random",
    preset: Annotated[
        str, typer.Option(help="Network sizes: quick, default or paper.")
    ] = "default",
    seed: Annotated[int, typer.Option(help="Seed of the random weights.")] = 0,
    student: Annotated[
        str,
        typer.Option(
            help="Student kind: diffusion, mlp or explicit (explicit-reference, for "
            "`rgd serve --pipeline explicit`)."
        ),
    ] = "diffusion",
    json_out: Annotated[
        bool, typer.Option("--json", help="Print the manifest summary as JSON.")
    ] = False,
) -> None:
    """Write `student.ts`, `generator.ts`, `decoder.ts` and `manifest.json` to `--out`."""
    if not random:
        fail(
            "only --random is available here; trained artifacts are written by the training "
            "commands (policies.export.export_artifact)"
        )
    import policies.config  # noqa: F401  (registers the presets)
    from policies.export import ExportError, export_random
    from policies.text_encoder import TextEncoderUnavailable
    from rgd.config import presets_for

    if preset not in presets_for("net.student"):
        fail(f"unknown preset {preset!r}; known: {presets_for('net.student')}")
    if student not in ("diffusion", "mlp", "explicit"):
        fail(f"unknown student kind {student!r}; known: diffusion, mlp, explicit")
    try:
        path = export_random(out, seed=seed, name=name, preset=preset, student=student)
    except (ExportError, TextEncoderUnavailable, OSError) as e:
        fail(str(e), code=1)
    m = json.loads((path / "manifest.json").read_text())
    sizes = {f: (path / f).stat().st_size for f in m["files"]}
    summary = {
        "path": str(path),
        "name": m["name"],
        "files": sizes,
        "total_mb": round(sum(sizes.values()) / 1e6, 2),
        "student_parameters": m["student"]["parameters"],
        "generator_parameters": m["generator"]["parameters"],
        "decoder_parameters": (m["decoder"] or {}).get("parameters"),
        "ddim_steps": m["ddim_steps"],
    }
    if json_out:
        typer.echo(json.dumps(summary))
    else:
        typer.echo(
            f"rgd export: wrote {path} ({summary['total_mb']} MB: "
            + ", ".join(f"{f} {s / 1e6:.1f} MB" for f, s in sizes.items())
            + f"; student {summary['student_parameters']:,} params, generator "
            f"{summary['generator_parameters']:,} params)"
        )
