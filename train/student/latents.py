"""The student's condition per clip and time: latent tokens made the way deployment makes
them, indexed by time exactly as the daemon indexes them.

A clip's latents are one or more token sequences (``variants``):

* ``encode``: the clip's HumanML3D features (``DATA/humanml3d/new_joint_vecs/NAME.npy``, or
  the source the G1 file's ``meta.source`` names) through the trained autoencoder's causal
  encoder, normalized as the generator's latents are;
* ``generate``: the clip's captions through a trained generator *as the daemon runs it*: the
  generator is exported into an artifact (``RUN/latents/generator``) and sampled by
  ``policies.artifact.GeneratorRunner`` with the clip's duration, as ``rgd prompt`` would.

The token used at a control step is ``rgd.daemon.controller.token_slot``: the elapsed time
is the clip frame's time (frame / 50 Hz from the clip's start, the daemon's "elapsed since
the motion started"), held at the last token after the end.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from policies.observation import LATENT_DIM, TOKEN_HZ
from rgd.daemon.controller import token_slot
from sim.g1_motion import G1Motion
from train.envs.motion_lib import MotionLibrary, select_motions


class LatentError(ValueError):
    """Latents cannot be made for a clip (no features, wrong size); the message names it."""


@dataclass
class ClipLatents:
    """Per clip (library order) a list of token sequences ``(n_i, 64)`` float32."""

    variants: list[list[np.ndarray]]
    fps: float
    token_hz: float = TOKEN_HZ
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for c, vs in enumerate(self.variants):
            if not vs or any(len(v) == 0 or v.shape[1:] != (LATENT_DIM,) for v in vs):
                raise LatentError(f"clip {c}: empty or malformed latent sequence")

    @property
    def num_clips(self) -> int:
        return len(self.variants)

    def slots(self, clip: np.ndarray, variant: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """Token row used by each env (the daemon's ``token_slot`` at frame / fps)."""
        return np.array(
            [
                token_slot(float(f) / self.fps, self.token_hz, len(self.variants[c][v]))
                for c, v, f in zip(clip, variant, frame, strict=True)
            ]
        )

    def tokens(self, clip: np.ndarray, variant: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """(N, 64) latent of each env at its current frame."""
        rows = self.slots(clip, variant, frame)
        return np.stack(
            [self.variants[c][v][r] for c, v, r in zip(clip, variant, rows, strict=True)]
        ).astype(np.float32)

    def draw(self, clip: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """A variant index per env for its (new) clip."""
        return np.array([int(rng.integers(len(self.variants[c]))) for c in clip], dtype=np.int64)


@dataclass
class IdleLatents:
    """The idle prompt's token sequences (one per seed), looped as the daemon loops its idle
    latent: the condition of the settle phase after a motion (``settle_latent=idle``)."""

    sequences: list[np.ndarray]
    token_hz: float = TOKEN_HZ

    def __post_init__(self) -> None:
        if not self.sequences or any(len(v) == 0 for v in self.sequences):
            raise LatentError("idle latent: empty token sequence")

    @property
    def length_s(self) -> np.ndarray:
        return np.array([len(v) / self.token_hz for v in self.sequences])

    def tokens(self, variant: np.ndarray, elapsed_s: np.ndarray) -> np.ndarray:
        """(N, 64) token of sequence ``variant`` at ``elapsed_s`` (looped)."""
        return np.stack(
            [
                self.sequences[v][token_slot(float(t), self.token_hz, len(self.sequences[v]), True)]
                for v, t in zip(variant, elapsed_s, strict=True)
            ]
        ).astype(np.float32)


def load_generator_runner(art_dir: Path):
    """An artifact's ``GeneratorRunner`` (what ``rgd serve`` runs), loaded once for the clips'
    latents and the idle latent."""
    from policies.artifact import load_artifact

    return load_artifact(art_dir).generator


def generate_idle_latents(
    gen, prompt: str, duration_s: float, variants: int, seed: int
) -> IdleLatents:
    """The idle prompt through ``gen`` (a ``GeneratorRunner``) as ``rgd serve`` generates it
    (its ``--seed`` is the first of ``variants`` consecutive seeds)."""
    seqs = [gen.generate(prompt, duration_s, seed + k) for k in range(variants)]
    return IdleLatents([np.asarray(z, np.float32) for z in seqs])


def clip_motions(
    data: str | Path, split: str | None, max_clips: int | None, families: tuple[str, ...] = ()
) -> list[G1Motion]:
    """The G1 motions a ``MotionLibrary.from_dir(data, split, max_clips, (), families)``
    holds, in order (for their captions and sources)."""
    return [m for _, m in select_motions(data, split, max_clips, (), families)]


def tracked_clips(
    data: str | Path, split: str | None, max_clips: int | None, families: tuple[str, ...] = ()
) -> tuple[MotionLibrary, list[G1Motion]]:
    """The library an evaluation tracks and its motions (captions, sources), from one read
    of the clip files."""
    motions = clip_motions(data, split, max_clips, families)
    return MotionLibrary.from_motions(motions), motions


def clip_prompt(m: G1Motion) -> tuple[str, float]:
    """The prompt that drives clip ``m`` in evaluation, as ``rgd prompt "TEXT" --duration
    S`` would: its first caption (else its name) and its duration [s]."""
    return (m.captions[0] if m.captions else m.name.replace("_", " ")), m.duration_s


def feature_path(data: str | Path, m: G1Motion) -> Path:
    """Where a G1 clip's HumanML3D features are: ``DATA/humanml3d/new_joint_vecs/NAME.npy``,
    else the file its ``meta.source`` names."""
    root = Path(data)
    own = root / "humanml3d" / "new_joint_vecs" / f"{m.name}.npy"
    if own.is_file():
        return own
    src = m.meta.get("source") or {}
    if src.get("dataset") and src.get("clip"):
        p = Path(src["dataset"]) / "new_joint_vecs" / f"{src['clip']}.npy"
        if p.is_file():
            return p
    raise LatentError(f"{m.name}: no HumanML3D features ({own} missing, no usable meta.source)")


@torch.no_grad()
def encode_clip_latents(ae, data: str | Path, motions: list[G1Motion]) -> list[np.ndarray]:
    """Normalized latents ``(n, 64)`` of each clip through the autoencoder's encoder."""
    from train.language.models import encode_clips

    feats = []
    for m in motions:
        p = feature_path(data, m)
        raw = np.load(p).astype(np.float32)
        if raw.ndim != 2 or raw.shape[1] != ae.feature_dim:
            raise LatentError(f"{p}: features {raw.shape}, the autoencoder takes {ae.feature_dim}")
        if not np.isfinite(raw).all():
            raise LatentError(f"{p}: features contain NaN or inf")
        if len(raw) < ae.downsample:
            raise LatentError(f"{p}: {len(raw)} frames, shorter than one token")
        feats.append(ae.normalize(torch.from_numpy(raw)))
    return [z.numpy().astype(np.float32) for z in encode_clips(ae.eval(), feats)]


def export_generator(generator_run: str | Path, out: Path) -> Path:
    """The generator of a run as the daemon loads it (an artifact with a placeholder
    student; only its generator is used here)."""
    from policies.export import export_artifact, random_modules
    from train.language.models import load_generator

    gen, ae, st = load_generator(generator_run)
    student = random_modules("quick", seed=0, feature_dim=ae.feature_dim)[0]
    return export_artifact(
        out, student, gen, None, name="student-training-generator",
        training_config={"generator_run": str(generator_run), "student": "placeholder"},
        data_hash=st.get("data_hash", ""),
    )  # fmt: skip


def generator_sha256(art_dir: Path) -> str:
    """The sha256 of an artifact's ``generator.ts`` as its manifest records it: which
    generator made a student's latents (an export beside another one is refused)."""
    import json

    from policies.manifest import GENERATOR_FILE, MANIFEST_FILE

    return json.loads((Path(art_dir) / MANIFEST_FILE).read_text())["files"][GENERATOR_FILE]


def generate_clip_latents(
    gen, motions: list[G1Motion], variants: int, seed: int
) -> list[list[np.ndarray]]:
    """Per clip ``variants`` token sequences generated from its captions (cycled) with its
    duration, through ``gen``, a ``GeneratorRunner`` (what ``rgd serve`` runs for ``rgd
    prompt``)."""
    out = []
    for c, m in enumerate(motions):
        caps = m.captions or [m.name.replace("_", " ")]
        out.append(
            [
                np.asarray(
                    gen.generate(caps[k % len(caps)], m.duration_s, seed + 1000 * c + k),
                    np.float32,
                )
                for k in range(variants)
            ]
        )
    return out


def build_latents(
    data: str | Path,
    motions: list[G1Motion],
    ae,
    latents: str = "encode",
    generator=None,
    variants: int = 1,
    seed: int = 0,
    fps: float = 50.0,
) -> ClipLatents:
    """The latents of ``motions`` (library order) by the configured source; ``generator``
    (a ``GeneratorRunner``) for the generated ones."""
    per_clip: list[list[np.ndarray]] = [[] for _ in motions]
    sources = []
    if latents in ("encode", "both"):
        for c, z in enumerate(encode_clip_latents(ae, data, motions)):
            per_clip[c].append(z)
        sources.append("encode")
    if latents in ("generate", "both"):
        if generator is None:
            raise LatentError(f"latents {latents!r} need a generator")
        for c, zs in enumerate(generate_clip_latents(generator, motions, variants, seed)):
            per_clip[c].extend(zs)
        sources.append("generate")
    return ClipLatents(per_clip, fps=fps, sources=tuple(sources))
