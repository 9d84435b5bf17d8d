"""Export a trained student (``RUN/student.pt``) as a deployable artifact (``RUN/artifact``).

The student is refused when the observation layout it was trained against (recorded in
``student.pt``) differs from this build's (``policies.observation.layout_manifest``): the
daemon would feed it a history it never saw. The generator is the ``--generator`` run's
(with its autoencoder's decoder); without one, an untrained generator of the preset's size
stands in and the manifest's ``training_config.generator`` says so plainly (the language side
re-exports with its trained generator). The manifest carries the student's training config,
the hash of the motion data it was trained on and the code commit.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from policies.config import StudentConfig
from policies.export import ExportError, export_artifact, random_modules
from policies.manifest import robot_fields
from policies.student import build_student
from train.language.export import generation_metrics
from train.language.report import RESULT_JSON
from train.student.runner import STUDENT_FILE
from train.teacher.checkpoint import teacher_excluded_families

PLACEHOLDER_GENERATOR = (
    "untrained placeholder (policies.export.random_modules); re-export with a trained generator"
)


def check_layout(trained: dict, history_dim: int) -> None:
    """``ExportError`` naming the layout keys that differ from this build."""
    want = robot_fields()
    if trained != want["observation"]:
        keys = sorted(
            k for k in set(trained) | set(want["observation"])
            if trained.get(k) != want["observation"].get(k)
        )  # fmt: skip
        raise ExportError(
            f"manifest.observation: the student was trained against a different observation "
            f"layout (keys {keys}); retrain it on this build"
        )
    if history_dim != want["history_dim"]:
        raise ExportError(
            f"manifest.history_dim: student takes {history_dim}, this build {want['history_dim']}"
        )


def load_student(path: str | Path) -> tuple[torch.nn.Module, dict]:
    blob = torch.load(Path(path), weights_only=False)
    student = build_student(StudentConfig.model_validate(blob["net"]))
    student.load_state_dict(blob["state_dict"])
    return student.eval(), blob


def export_student(
    run_dir: str | Path,
    out: str | Path | None = None,
    name: str | None = None,
    generator: str | Path | None = None,
    tracking: list[str | Path] | tuple[str | Path, ...] = (),
) -> Path:
    """Write ``out`` (default ``RUN/artifact``) from ``RUN/student.pt``; returns it. The
    generator is ``generator`` if given (a student trained on encoded latents gets the
    language side's generator this way), else the run's own ``--generator``. ``tracking``:
    ``rgd eval tracking --json`` files of this student, written into ``manifest.metrics``
    with the generator run's generation metrics."""
    from train.language.models import build_autoencoder, load_generator, read_model

    run = Path(run_dir)
    student, blob = load_student(run / STUDENT_FILE)
    check_layout(blob.get("layout", {}), student.cfg.history_dim)
    tc = blob["train_config"]
    training = {
        "student": tc, "iteration": blob["iteration"], "teacher": tc["teacher"],
        "latent_sources": blob.get("latent_sources"), "autoencoder_run": tc["autoencoder"],
    }  # fmt: skip
    ae_state = read_model(tc["autoencoder"], "autoencoder")
    held = {"student": list(tc.get("exclude_families", [])),
            "teacher": teacher_excluded_families(tc["teacher"]),
            "autoencoder": _excluded(ae_state)}  # fmt: skip
    gen_run = str(generator) if generator is not None else tc.get("generator")
    if gen_run:
        gen, ae, st = load_generator(gen_run)
        same_latents(st["autoencoder"], ae_state, gen_run, tc["autoencoder"])
        training.update(generator=gen_run, generator_step=st.get("step"))
        held["generator"] = _excluded(st)
    else:
        gen = random_modules("default", seed=0)[1]
        ae = build_autoencoder(ae_state)
        training["generator"] = PLACEHOLDER_GENERATOR
    training["excluded_families"] = held
    metrics = tracking_metrics(tracking, student.cfg.kind)
    if gen_run:
        metrics.update(generation_metrics(Path(gen_run) / "eval" / RESULT_JSON))
    art = Path(out) if out is not None else run / "artifact"
    return export_artifact(
        art, student, gen, ae, name=name or f"student-{student.cfg.kind}",
        training_config=training, data_hash=blob["data_hash"], metrics=metrics,
    )  # fmt: skip


LCM_SUCCESS_GOAL = 0.85
TRACKING_KEYS = ("clips", "success", "tracked", "e_mpjpe", "e_mpkpe", "e_mpkpe_global")


def tracking_metrics(paths, kind: str) -> dict:
    """``{"tracking": {"MODE/LATENTS": {...}}}`` from ``rgd eval tracking`` JSONs of a ``kind``
    student; a file of another student kind, or not a tracking result, is refused by name."""
    out: dict = {}
    for p in paths:
        try:
            r = json.loads(Path(p).read_text())
            row = {k: r[k] for k in TRACKING_KEYS}
            key, measured = f"{r['mode']}/{r['latents']}", r["student"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ExportError(f"{p}: not an `rgd eval tracking --json` result ({e})") from None
        if measured != kind:
            raise ExportError(f"{p}: measured a {measured} student, this one is {kind}")
        row.update(data=r["data"], split=r["split"], measured_on=r["artifact"])
        out[key] = row
    lcm = out.get("through_lcm/generate")
    if lcm is not None:  # the control side's goal for a latent student (issue 7)
        out["goals"] = {"through_lcm_success": LCM_SUCCESS_GOAL,
                        "through_lcm_success_met": lcm["success"] >= LCM_SUCCESS_GOAL}  # fmt: skip
    return {"tracking": out} if out else {}


def same_latents(gen_ae: dict, student_ae: dict, gen_run: str, ae_run: str) -> None:
    """The student reads latents of its own autoencoder: a generator trained on another one
    would speak a latent language the student never learnt. Refused, naming both."""
    a, b = gen_ae["state_dict"], student_ae["state_dict"]
    if a.keys() != b.keys() or not all(torch.equal(a[k], b[k]) for k in a):
        raise ExportError(
            f"generator {gen_run} was trained on autoencoder {gen_ae.get('path', '?')}, not on "
            f"the student's {ae_run}: its latents would mean other motions"
        )


def _excluded(model_state: dict) -> list[str]:
    """The families a language model's run excluded (its saved ``train_config``)."""
    return list((model_state.get("train_config") or {}).get("exclude_families", []))
