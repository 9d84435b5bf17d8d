"""The artifact manifest (``manifest.json``) and the checks a loader applies to it.

A deployable artifact is trusted only if every field that ties it to the robot and to the
observation layout agrees with this build: schema version, robot, joint order, layout,
dimensions, home pose, gains, rates, and the sha256 of every file. A refusal is an
``ArtifactError`` whose message starts with the field (``manifest.joint_order: ...``) or the
file (``student.ts: sha256 mismatch ...``).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from policies.observation import (
    ACTION_DIM,
    ACTION_SCALE,
    CONTROL_HZ,
    HISTORY_DIM,
    LATENT_DIM,
    REFERENCE_DIM,
    TOKEN_HZ,
    layout_manifest,
)
from sim.g1_facts import G1, G1Facts

SCHEMA_VERSION = 1
MANIFEST_FILE = "manifest.json"
STUDENT_FILE, GENERATOR_FILE, DECODER_FILE = "student.ts", "generator.ts", "decoder.ts"
REQUIRED_FILES = (STUDENT_FILE, GENERATOR_FILE)


class ArtifactError(ValueError):
    """An artifact that must not be used; the message starts with the offending field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TextEncoderInfo(_Strict):
    package: str
    version: str
    sha256: str
    dim: int = 384
    max_tokens: int = 64
    pooling: str = "mean_l2"


class StudentInfo(_Strict):
    kind: Literal["diffusion", "mlp", "explicit"]
    condition: Literal["latent", "reference"]
    condition_dim: int
    parameters: int
    table_steps: list[int]
    config: dict[str, Any] = Field(default_factory=dict)


class GeneratorInfo(_Strict):
    parameters: int
    token_dim: int
    max_tokens: int
    objective: Literal["ddpm_eps", "sit_velocity"]
    sampler: Literal["ddim", "euler", "heun"]
    sampling_steps: int
    table_steps: list[int]
    cfg_scale: float
    temperature: float
    order: Literal["temporal", "iterative"]
    iterative_steps: int
    first_chunk_tokens: int
    chunk_tokens: int
    config: dict[str, Any] = Field(default_factory=dict)


class DecoderInfo(_Strict):
    parameters: int
    feature_dim: int
    feature_fps: float
    downsample: int
    output: Literal["raw"] = "raw"
    config: dict[str, Any] = Field(default_factory=dict)


class Manifest(_Strict):
    """Everything a loader needs to trust and run an artifact (DESIGN.md, Artifacts)."""

    schema_version: int
    name: str
    created_utc: str
    robot: str
    num_joints: int
    joint_order: list[str]
    home_q: list[float]
    kp: list[float]
    kd: list[float]
    observation: dict[str, Any]
    action_dim: int
    action_scale: float
    control_hz: float
    history_dim: int
    ddim_steps: int = Field(ge=1)
    latent_dim: int
    token_hz: float
    student: StudentInfo
    generator: GeneratorInfo
    decoder: DecoderInfo | None = None
    text_encoder: TextEncoderInfo
    training_config: dict[str, Any] = Field(default_factory=dict)
    data_hash: str = ""
    code_commit: str = ""
    metrics: dict[str, Any] = Field(default_factory=dict)
    files: dict[str, str]


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def robot_fields(facts: G1Facts = G1) -> dict[str, Any]:
    """Manifest fields taken from the robot facts and this build's layout."""
    s = facts.summary()
    return {
        "robot": s["robot"],
        "num_joints": s["num_joints"],
        "joint_order": s["joint_order"],
        "home_q": [float(x) for x in facts.home_q],
        "kp": [float(x) for x in facts.kp],
        "kd": [float(x) for x in facts.kd],
        "observation": layout_manifest(),
        "action_dim": ACTION_DIM,
        "action_scale": ACTION_SCALE,
        "control_hz": CONTROL_HZ,
        "history_dim": HISTORY_DIM,
        "latent_dim": LATENT_DIM,
        "token_hz": TOKEN_HZ,
    }


def read_manifest(art_dir: Path) -> Manifest:
    path = art_dir / MANIFEST_FILE
    if not path.is_file():
        raise ArtifactError(f"{MANIFEST_FILE}: missing in {art_dir}")
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ArtifactError(f"{MANIFEST_FILE}: unreadable ({e})") from None
    if not isinstance(raw, dict):
        raise ArtifactError(f"{MANIFEST_FILE}: not a JSON object")
    if raw.get("schema_version") != SCHEMA_VERSION:
        raise ArtifactError(
            f"manifest.schema_version: {raw.get('schema_version')!r} is not the supported "
            f"{SCHEMA_VERSION}"
        )
    try:
        return Manifest.model_validate(raw)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(x) for x in err["loc"])
        raise ArtifactError(f"manifest.{loc}: {err['msg']}") from None


def _first_diff(a: list, b: list) -> str:
    if len(a) != len(b):
        return f"{len(a)} entries, the robot has {len(b)}"
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        if x != y:
            return f"first difference at {i}: {x!r} vs the robot's {y!r}"
    return "equal"


def _check_numbers(field: str, got: list[float], want: list[float], names: list[str]) -> None:
    if len(got) != len(want):
        raise ArtifactError(
            f"manifest.{field}: {len(got)} values, the robot has {len(want)} joints"
        )
    for n, g, w in zip(names, got, want, strict=True):
        if not math.isclose(g, w, rel_tol=1e-6, abs_tol=1e-6):
            raise ArtifactError(f"manifest.{field}: differs from the robot (joint {n}: {g} vs {w})")


def check_manifest(m: Manifest, facts: G1Facts = G1) -> None:
    """Raise ``ArtifactError`` naming the first field that disagrees with this robot/build."""
    want = robot_fields(facts)
    for field in ("robot", "num_joints"):
        if getattr(m, field) != want[field]:
            raise ArtifactError(
                f"manifest.{field}: {getattr(m, field)!r} differs from the robot's {want[field]!r}"
            )
    if m.joint_order != want["joint_order"]:
        raise ArtifactError(
            "manifest.joint_order: differs from the robot "
            f"({_first_diff(m.joint_order, want['joint_order'])})"
        )
    names = want["joint_order"]
    for field in ("home_q", "kp", "kd"):
        _check_numbers(field, getattr(m, field), want[field], names)
    if m.observation != want["observation"]:
        keys = sorted(
            k
            for k in set(m.observation) | set(want["observation"])
            if m.observation.get(k) != want["observation"].get(k)
        )
        raise ArtifactError(f"manifest.observation: differs from this build's layout (keys {keys})")
    for field in ("action_dim", "history_dim", "latent_dim"):
        if getattr(m, field) != want[field]:
            raise ArtifactError(
                f"manifest.{field}: {getattr(m, field)} differs from this build's {want[field]}"
            )
    for field in ("action_scale", "control_hz", "token_hz"):
        if not math.isclose(getattr(m, field), want[field], rel_tol=1e-9):
            raise ArtifactError(
                f"manifest.{field}: {getattr(m, field)} differs from this build's {want[field]}"
            )
    cond_dim = LATENT_DIM if m.student.condition == "latent" else REFERENCE_DIM
    if m.student.condition_dim != cond_dim:
        raise ArtifactError(
            f"manifest.student.condition_dim: {m.student.condition_dim} does not fit condition "
            f"{m.student.condition!r} ({cond_dim})"
        )
    if m.ddim_steps not in m.student.table_steps:
        raise ArtifactError(
            f"manifest.ddim_steps: {m.ddim_steps} not among the student's tables "
            f"{m.student.table_steps}"
        )
    if m.generator.token_dim != LATENT_DIM:
        raise ArtifactError(
            f"manifest.generator.token_dim: {m.generator.token_dim} != latent_dim {LATENT_DIM}"
        )


def check_files(m: Manifest, art_dir: Path) -> None:
    """Every required file is listed and present, and every listed file matches its sha256."""
    for f in REQUIRED_FILES:
        if f not in m.files:
            raise ArtifactError(f"manifest.files: {f} is not listed")
    if m.decoder is not None and DECODER_FILE not in m.files:
        raise ArtifactError(f"manifest.files: {DECODER_FILE} is not listed (decoder is set)")
    for name, digest in m.files.items():
        p = art_dir / name
        if Path(name).name != name:
            raise ArtifactError(f"manifest.files: {name!r} is not a plain file name")
        if not p.is_file():
            raise ArtifactError(f"{name}: missing in {art_dir}")
        got = sha256_file(p)
        if got != digest:
            raise ArtifactError(
                f"{name}: sha256 mismatch (manifest {digest[:12]}, file {got[:12]})"
            )


def untrained_parts(manifest: Manifest) -> list[str]:
    """Which networks of an artifact are untrained placeholders (``rgd export --random``, a
    student exported without a generator, a language export without a student), from what
    the exporter recorded in ``training_config``."""
    tc = manifest.training_config
    if tc.get("random"):
        return ["student", "generator", "autoencoder"]
    return [k for k in ("student", "generator")
            if isinstance(tc.get(k), str) and "placeholder" in tc[k]]  # fmt: skip
