"""The two ways a prompt becomes what the student is conditioned on, with stage timings.

``latent`` (the method): text encoding -> generator -> latent tokens (64 values, 5 per s),
streamed chunk by chunk; the student reads the token for the elapsed time.

``explicit`` (the baseline the paper compares with): text encoding -> generator -> all latent
tokens -> the artifact's decoder -> human motion (HumanML3D features -> 22 joints,
``sim.human_features``) -> retargeting to the G1 (``sim.retarget``, ``fast`` IK or the
1000-iteration ``phc`` optimisation) -> the 69-value reference target of every 50 Hz frame
(``policies.observation.motion_reference``), which the explicit-reference student tracks.
Decoding and retargeting need the whole clip (the retargeter smooths, places contacts and,
for ``phc``, optimises over all frames), so this pipeline delivers one chunk at the end.

Both run in the generator worker process (``rgd.daemon.generator_worker``), off the control
path, and yield ``(rows, stages)``: ``stages`` holds the cumulative milliseconds spent so far
in ``text``, ``generate``, ``decode`` and ``retarget`` (0 for stages a pipeline does not have).
Nothing here imports training code.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Pipeline = Literal["latent", "explicit"]
STAGES = ("text", "generate", "decode", "retarget")


@dataclass
class Stages:
    """Cumulative time per stage [ms] for one prompt."""

    ms: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))

    def add(self, stage: str, t0: float) -> float:
        """Charge ``perf_counter() - t0`` to ``stage``; returns the new ``perf_counter()``."""
        t = time.perf_counter()
        self.ms[stage] += (t - t0) * 1e3
        return t

    def copy(self) -> dict[str, float]:
        return dict(self.ms)


@dataclass
class ExplicitMotion:
    """What the explicit pipeline made of one prompt (kept for tests and evaluation)."""

    tokens: np.ndarray  # (N, 64)
    features: np.ndarray  # (4N, 263) raw HumanML3D features at 20 fps
    joints: np.ndarray  # (4N, 22, 3) human joints
    motion: object  # sim.g1_motion.G1Motion at 50 Hz
    reference: np.ndarray  # (T, 69) float32


def decode_to_joints(decoder, tokens: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Latent tokens -> (raw features, human joints) with the artifact's decoder."""
    from sim.human_features import features_to_joints

    feats = decoder.decode(tokens)
    return feats, features_to_joints(feats)


def retarget_reference(joints: np.ndarray, fps: float, setting: str, cfg=None):
    """Human joints -> (G1Motion, (T, 69) reference rows): the same ``retarget`` the data
    build uses, then the reference target of every frame."""
    from policies.observation import motion_reference
    from sim.retarget.api import retarget

    m = retarget(joints, fps=fps, setting=setting, cfg=cfg)
    ref = motion_reference(m.root_pos, m.root_quat, m.joint_pos, m.keybody_pos, m.fps)
    return m, ref


class PromptPipeline:
    """``stream(text, duration_s, seed)`` yields ``(rows, stages)`` for one prompt."""

    def __init__(self, art, pipeline: Pipeline = "latent", retarget: str = "fast"):
        if pipeline not in ("latent", "explicit"):
            raise ValueError(f"unknown pipeline {pipeline!r} (latent or explicit)")
        if retarget not in ("fast", "phc"):
            raise ValueError(f"unknown retarget setting {retarget!r} (fast or phc)")
        self.gen, self.dec = art.generator, art.decoder
        self.pipeline, self.retarget = pipeline, retarget
        self.feature_fps = float(art.manifest.decoder.feature_fps) if art.decoder else 20.0
        if pipeline == "explicit" and self.dec is None:
            raise ValueError("the explicit pipeline needs the artifact's decoder")
        self.last: ExplicitMotion | None = None

    def stream(
        self, text: str, duration_s: float | None, seed: int
    ) -> Iterator[tuple[np.ndarray, dict[str, float]]]:
        st = Stages()
        t = time.perf_counter()
        self.gen.encoder.encode(text)  # cached: the generator's own encode below is a hit
        t = st.add("text", t)
        if self.pipeline == "latent":
            for chunk in self.gen.stream(text, duration_s, seed):
                t = st.add("generate", t)
                yield np.asarray(chunk, np.float32), st.copy()
                t = time.perf_counter()  # time spent by the consumer is not ours
            return
        tokens = np.concatenate(list(self.gen.stream(text, duration_s, seed)), axis=0)
        t = st.add("generate", t)
        feats, joints = decode_to_joints(self.dec, tokens)
        t = st.add("decode", t)
        motion, ref = retarget_reference(joints, self.feature_fps, self.retarget)
        st.add("retarget", t)
        self.last = ExplicitMotion(tokens, feats, joints, motion, ref)
        yield ref, st.copy()

    def run(self, text: str, duration_s: float | None, seed: int):
        """All rows at once (``stream`` concatenated) and the final stage timings."""
        rows, last = [], {}
        for r, st in self.stream(text, duration_s, seed):
            rows.append(r)
            last = st
        return np.concatenate(rows, axis=0), last
