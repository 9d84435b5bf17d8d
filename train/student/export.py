"""Export a trained student (``RUN/student.pt``) as a deployable artifact (``RUN/artifact``).

The student is refused when the observation layout it was trained against (recorded in
``student.pt``) differs from this build's (``policies.observation.layout_manifest``): the
daemon would feed it a history it never saw. The generator is the ``--generator`` run's
(with its autoencoder's decoder), or an artifact's ``generator.ts`` and ``decoder.ts`` copied
as they are (``policies.export.export_with_language``); without one, an untrained generator
of the preset's size stands in and the manifest's ``training_config.generator`` says so
plainly (the language side re-exports with its trained generator). The manifest carries the
student's training config, the hash of the motion data it was trained on and the code commit.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from policies.config import StudentConfig
from policies.export import (
    ExportError,
    export_artifact,
    export_with_language,
    language_of,
    random_modules,
)
from policies.manifest import GENERATOR_FILE, robot_fields
from policies.student import build_student
from train.language.export import generation_metrics
from train.language.report import RESULT_JSON
from train.student.config import is_artifact_dir
from train.student.runner import STUDENT_FILE
from train.student.teachers import families_unseen_by_labellers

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


def _generator_provenance(lang: dict) -> dict:
    """Where the generator of artifact ``lang`` (its manifest) was trained. An artifact that
    itself shipped a generator copied from another artifact (a student's, e.g. the shipped
    default) passes that origin on, so the chain names the language run, not the last copy."""
    ltc = lang.get("training_config") or {}
    if "generator_run" in ltc:  # a copy of a copy
        return {
            "generator_artifact": ltc.get("generator_artifact"),
            "generator_run": ltc["generator_run"],
            "generator_step": ltc.get("generator_step"),
            "generator_via": [*ltc.get("generator_via", []), lang["name"]],
        }
    return {
        "generator_artifact": lang["name"],
        "generator_run": ltc.get("generator"),
        "generator_step": ltc.get("generator_step"),
    }


def export_student(
    run_dir: str | Path,
    out: str | Path | None = None,
    name: str | None = None,
    generator: str | Path | None = None,
    tracking: list[str | Path] | tuple[str | Path, ...] = (),
) -> Path:
    """Write ``out`` (default ``RUN/artifact``) from ``RUN/student.pt``; returns it. The
    generator is ``generator`` if given (a student trained on encoded latents gets the
    language side's generator this way), else the run's own ``--generator``; either may be
    an artifact folder, whose generator and decoder are then shipped as they are.
    ``tracking``: ``rgd eval tracking --json`` files of this student, written into
    ``manifest.metrics`` with the generator's generation metrics."""
    run = Path(run_dir)
    student, blob = load_student(run / STUDENT_FILE)
    check_layout(blob.get("layout", {}), student.cfg.history_dim)
    tc = blob["train_config"]
    training = {
        "student": tc, "iteration": blob["iteration"], "teacher": tc["teacher"],
        "latent_sources": blob.get("latent_sources"), "autoencoder_run": tc.get("autoencoder"),
        "teacher_sha256": blob.get("teacher_sha256"),
    }  # fmt: skip
    labellers = tc["teacher"], tc.get("family_teachers", {})
    held = {"student": list(tc.get("exclude_families", [])),
            "teacher": families_unseen_by_labellers(*labellers)}  # fmt: skip
    gen_src = str(generator) if generator is not None else tc.get("generator")
    metrics = tracking_metrics(tracking, student.cfg.kind)
    art = Path(out) if out is not None else run / "artifact"
    common = {"name": name or f"student-{student.cfg.kind}", "data_hash": blob["data_hash"]}
    if gen_src and is_artifact_dir(gen_src):
        lang = artifact_language(gen_src, blob, run)
        ltc = lang.get("training_config") or {}
        src_held = ltc.get("excluded_families") or {}
        training.update(
            generator=gen_src, **_generator_provenance(lang),
            autoencoder_run=training["autoencoder_run"] or ltc.get("autoencoder_run"),
        )  # fmt: skip
        held.update(autoencoder=list(src_held.get("autoencoder", [])),
                    generator=list(src_held.get("generator", [])))  # fmt: skip
        training["excluded_families"] = held
        if (lang.get("metrics") or {}).get("generation"):
            metrics["generation"] = lang["metrics"]["generation"]
        return export_with_language(
            art, student, gen_src, training_config=training, metrics=metrics, **common
        )
    return _export_with_runs(student, tc, gen_src, training, held, metrics, art, common)


def _export_with_runs(student, tc, gen_run, training, held, metrics, art, common) -> Path:
    """The language side from the generator and autoencoder runs (re-exported)."""
    from train.language.models import (
        autoencoder_excluded,
        build_autoencoder,
        excluded_families,
        load_generator,
        read_model,
    )

    ae_state = read_model(tc["autoencoder"], "autoencoder") if tc.get("autoencoder") else None
    if gen_run:
        gen, ae, st = load_generator(gen_run)
        if ae_state is not None:
            same_latents(st["autoencoder"], ae_state, gen_run, tc["autoencoder"])
        training.update(generator=gen_run, generator_step=st.get("step"))
        held["autoencoder"] = excluded_families(ae_state) if ae_state else autoencoder_excluded(st)
        held["generator"] = excluded_families(st)
        metrics.update(generation_metrics(Path(gen_run) / "eval" / RESULT_JSON))
    else:
        gen = random_modules("default", seed=0)[1]
        ae = build_autoencoder(ae_state) if ae_state is not None else None
        held["autoencoder"] = excluded_families(ae_state) if ae_state is not None else []
        training["generator"] = PLACEHOLDER_GENERATOR
    training["excluded_families"] = held
    return export_artifact(art, student, gen, ae, training_config=training, metrics=metrics,
                           **common)  # fmt: skip


def artifact_language(art_dir: str, blob: dict, run: Path) -> dict:
    """The manifest of the artifact whose generator a student is to ship with, once it is
    certain the student reads that generator's latents: trained on latents it generated
    (the same ``generator.ts``, by sha256), or an explicit-reference student (which needs
    its decoder). Anything else is refused, naming both."""
    lang = language_of(art_dir)
    mine = lang["files"][GENERATOR_FILE]
    kind = blob["net"].get("kind")
    if kind == "explicit":
        if not lang.get("decoder"):
            raise ExportError(f"{art_dir}: no decoder.ts; the explicit pipeline decodes latents")
        return lang
    sources = blob.get("latent_sources") or []
    if "encode" in sources:
        raise ExportError(
            f"{run} was trained on latents encoded by autoencoder "
            f"{blob['train_config'].get('autoencoder')}; the generator of {art_dir} may speak "
            "another latent language: train the student on it (--generator DIR --latents generate)"
        )
    if blob.get("generator_sha256") != mine:
        raise ExportError(
            f"{run} was trained on the latents of generator.ts sha256 "
            f"{blob.get('generator_sha256')}, {art_dir} ships {mine}"
        )
    return lang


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
