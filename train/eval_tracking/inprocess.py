"""In-process tracking with a student artifact on the batched environment.

The artifact's own ``student.ts`` (its batched path) drives ``TrackingEnv`` under the
evaluation settings the teacher is measured with (``train.teacher.evaluate``: each clip once
from its first frame, no randomization, the ``rgd sim`` latency of 18-30 ms, no early end).
Its inputs are what ``rgd serve`` feeds it: the 750-value history of
``policies.observation.proprio`` steps, and the latent token the daemon's ``token_slot``
picks for the elapsed time, from the clip's caption through the artifact's generator with
the clip's duration (``rgd prompt "CAPTION" --duration T``), or encoded from the clip with an
autoencoder; the explicit-reference student gets the reference targets. Its action becomes
``q_des = home + action_scale * action`` with the manifest's home and scale.
"""

from __future__ import annotations

import numpy as np
import torch

from policies.ensemble import chunk_settings, ensembled_act, make_ensemble
from policies.observation import ACTION_DIM, REFERENCE_DIM
from train.envs.config import TrackingEnvConfig
from train.envs.motion_lib import MotionLibrary
from train.envs.tracking_env import TrackingEnv
from train.eval_tracking.report import align_reference
from train.student.latents import ClipLatents, build_latents, clip_prompt
from train.teacher.evaluate import Act, record_clips


def artifact_act(
    art,
    latents: ClipLatents | None,
    references: list[np.ndarray] | None = None,
    steps: int | None = None,
    ensemble: float | str = "manifest",
) -> Act:
    """Joint targets of the artifact's student for every env (zero DDIM noise).

    An explicit-reference student sees the env's reference target of its clip, or, with
    ``references`` (one (T, 69) array per clip, ``rgd.daemon.pipeline``), the row of the
    pipeline's own reference at the env's frame (held at its last row). ``steps``: DDIM
    steps other than the manifest's (one of the student's ``table_steps``). ``ensemble``: an
    action-chunk student's temporal ensembling, as the manifest says, "off" or a decay; each
    new env (a wave of clips) starts without chunks, as the daemon does from rest."""
    module = art.student.module
    horizon, decay = chunk_settings(art.manifest.student.config)
    if ensemble != "manifest":
        decay = None if ensemble == "off" else float(ensemble)
    if decay is not None and horizon == 1:
        raise ValueError("temporal ensembling needs a student with an action_horizon above 1")
    held: dict = {}  # the env the chunks belong to, and its ensemble
    explicit = art.manifest.student.condition == "reference"
    home = np.asarray(art.manifest.home_q)
    scale = float(art.manifest.action_scale)
    if not explicit and latents is None:
        raise ValueError("a latent-conditioned student needs latents")

    def act(env: TrackingEnv) -> np.ndarray:
        hist = torch.from_numpy(env.student_obs())
        if explicit and references is not None:
            cond = np.stack([references[c][min(f, len(references[c]) - 1)]
                             for c, f in zip(env.clip, env.frame, strict=True)])  # fmt: skip
            cond = cond.astype(np.float32)
        elif explicit:
            cond = env.obs[:, -REFERENCE_DIM:].astype(np.float32)
        else:
            cond = latents.tokens(env.clip, np.zeros(env.n, np.int64), env.frame)
        c, n = torch.from_numpy(cond), torch.zeros(env.n, ACTION_DIM)
        with torch.inference_mode():
            if decay is not None:
                k = art.manifest.ddim_steps if steps is None else steps
                if held.get("env") is not env:  # a new wave of clips starts without chunks
                    held["env"], held["ens"] = env, make_ensemble(env.n, horizon, ACTION_DIM, decay)
                a = ensembled_act(module, held["ens"], hist, c, n, k)
            else:
                a = module(hist, c, n) if steps is None else module.act_steps(hist, c, n, steps)
                a = a.double().numpy()
        return home + scale * a

    return act


def clip_latents(art, motions, cfg, data: str) -> ClipLatents | None:
    """One token sequence per clip, made as ``cfg.latents`` says."""
    if art.manifest.student.condition == "reference":
        return None
    if cfg.latents == "encode":
        from train.language.models import load_autoencoder

        ae, _ = load_autoencoder(cfg.autoencoder)
        return build_latents(data, motions, ae, "encode")
    seqs = []
    for k, m in enumerate(motions):
        text, dur = clip_prompt(m)
        seqs.append([np.asarray(art.generator.generate(text, dur, cfg.seed + k), np.float32)])
    return ClipLatents(seqs, fps=50.0, sources=("generate",))


def pipeline_references(art, motions, cfg) -> list[np.ndarray]:
    """The explicit pipeline's reference of every clip, from its caption and duration (the
    prompt ``rgd eval tracking --through-lcm`` sends)."""
    from rgd.daemon.pipeline import PromptPipeline

    pipe = PromptPipeline(art, "explicit", cfg.retarget)
    return [pipe.run(*clip_prompt(m), cfg.seed + k)[0] for k, m in enumerate(motions)]


def run_inprocess(
    art, lib: MotionLibrary, motions, cfg, data: str, steps: int | None = None
) -> dict[int, dict]:
    """Records (``train.eval_tracking.report``) of every clip of ``lib``."""
    latents = clip_latents(art, motions, cfg, data)
    refs = None
    if art.manifest.student.condition == "reference" and cfg.reference == "pipeline":
        refs = pipeline_references(art, motions, cfg)
    stand = cfg.start == "stand"
    env_cfg = TrackingEnvConfig(
        residual=False,
        seed=cfg.seed if cfg.sim_seed is None else cfg.sim_seed,
        start_pose="stand" if stand else "reference",
    )
    act = artifact_act(art, latents, refs, steps, cfg.ensemble)
    rec = record_clips(act, lib, env_cfg, list(range(lib.num_clips)), cfg.max_envs)
    return {c: align_reference(r) for c, r in rec.items()} if stand else rec
