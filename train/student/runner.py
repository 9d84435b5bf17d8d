"""``run_train_student``: DAgger from a trained teacher, resumable, then the artifact.

The run folder holds ``config.json`` (the resolved config), ``metrics.jsonl`` (one line per
iteration: beta, losses, the probe set's imitation loss, episodes, env steps/s), ``tb/`` (the
same as TensorBoard scalars), ``checkpoints/`` (student, optimizer, the aggregated buffer,
the environments and every RNG: ``--resume`` continues where the run stopped), ``student.pt``
(the final network with the observation layout it was trained against) and ``artifact/``.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from policies.observation import layout_manifest
from policies.student import build_student
from train.envs.clip_sampling import check_family_weights
from train.envs.config import AssistConfig, DRConfig, TerminationConfig, TrackingEnvConfig
from train.envs.motion_lib import MotionLibrary, select_motions
from train.envs.tracking_env import TrackingEnv
from train.student.config import StudentTrainConfig
from train.student.dagger import (
    DaggerCollector,
    NonFiniteRollout,
    ReplayBuffer,
    beta_at,
    imitation_loss,
    update,
)
from train.student.fresh_export import (
    changed_sources,
    export_in_fresh_process,
    policy_source_stamps,
)
from train.student.latents import (
    IdleLatents,
    LatentError,
    build_latents,
    export_generator,
    generate_idle_latents,
    generator_sha256,
    load_generator_runner,
)
from train.student.teachers import (
    LabelTeachers,
    check_teachers_unchanged,
    teacher_files_sha256,
)
from train.teacher import checkpoint as ck
from train.teacher.runner import TrainingStopped, _Stop

Progress = Callable[[int, int, dict], None]
STUDENT_FILE = "student.pt"
ENV_FILE = "env.json"
PROBE_SIZE = 1024


def data_hash(paths: list[Path]) -> str:
    """sha256 over the names and bytes of the motion files trained on."""
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode() + b"\0" + hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def student_env_config(teacher_env: dict, cfg: StudentTrainConfig) -> TrackingEnvConfig:
    """The teacher's environment (its action mode and observation sizes must hold), with the
    student run's env count, seed, fixed termination, randomization switch and, where the run
    names them, its own family draw weights."""
    fields = {**teacher_env, "num_envs": cfg.num_envs, "nthread": cfg.nthread, "seed": cfg.seed}
    if cfg.clip_family_weights is not None:
        fields["clip_family_weights"] = cfg.clip_family_weights
    fields["hold_s"] = cfg.dagger.settle_s
    fields["stand_start_prob"] = cfg.dagger.stand_start_prob
    thr = cfg.dagger.termination_m
    fields["termination"] = TerminationConfig(start_m=thr, end_m=thr, schedule="fixed").model_dump()
    fields["assist"] = AssistConfig().model_dump()  # the student learns what it will meet: none
    if not cfg.domain_randomization:
        fields["dr"] = DRConfig(enabled=False).model_dump()
    return TrackingEnvConfig.model_validate(fields)


class StudentTrainer:
    """Holds the run's state; ``iterate`` does one DAgger iteration."""

    def __init__(self, cfg: StudentTrainConfig, resume: bool = False):
        from train.language.models import load_autoencoder

        self.cfg = cfg
        self.run_dir = Path(cfg.out)
        self.ckpt_dir = self.run_dir / "checkpoints"
        torch.set_num_threads(cfg.torch_threads)
        teacher, teacher_env = ck.load_teacher(cfg.teacher)
        if teacher_env is None:
            raise FileNotFoundError(f"{cfg.teacher}: the teacher file records no environment")
        self.env_cfg = student_env_config(teacher_env, cfg)
        sel = select_motions(cfg.data, cfg.train_split, cfg.max_clips, cfg.exclude_families)
        self.motions = [m for _, m in sel]
        self.lib = MotionLibrary.from_motions(self.motions)
        self._check_draw_weights()
        self.teachers = LabelTeachers.load(
            teacher, teacher_env, cfg.family_teachers, self.lib.families, cfg.data
        )
        self.teacher_sha256 = teacher_files_sha256(cfg.teacher, cfg.family_teachers)
        resumed = self._resume_state() if resume else None  # refused before the slow start-up
        self.data_hash = data_hash([p for p, _ in sel])
        self.explicit = cfg.net.kind == "explicit"
        if cfg.needs_idle_latent and cfg.generator is None:
            raise LatentError(
                f"dagger.settle_s={cfg.dagger.settle_s:g} needs --generator (the idle prompt's "
                "latent, as rgd serve makes it), or --set dagger.settle_s=0"
            )
        if cfg.needs_autoencoder and cfg.autoencoder is None:
            raise LatentError(f"latents {cfg.latents!r} need --autoencoder (an autoencoder run)")
        self.ae = load_autoencoder(cfg.autoencoder)[0] if cfg.needs_autoencoder else None
        self.generator_sha256: str | None = None  # the generator.ts that made the latents
        self.idle: IdleLatents | None = None  # the settle phase's condition
        self.latents = None if self.explicit else self._latents()
        torch.manual_seed(cfg.seed)
        self.student = build_student(cfg.net)
        d = cfg.dagger
        self.opt = torch.optim.AdamW(
            self.student.parameters(), lr=d.lr, weight_decay=d.weight_decay
        )
        self.buffer = ReplayBuffer(d.buffer_size, cfg.net.cond_dim, cfg.net.action_horizon)
        self.rng = np.random.default_rng(cfg.seed + 3)
        self.gen = torch.Generator().manual_seed(cfg.seed + 5)
        self.env = TrackingEnv(self.env_cfg, self.lib)
        self.collector = DaggerCollector(
            self.env, self.teachers, self.student, self.latents, self.buffer, self.explicit,
            self._ddim_steps(), d.noise, cfg.seed, idle=self.idle,
        )  # fmt: skip
        self.iteration, self.normalized = 0, False
        self.probe: dict[str, torch.Tensor] | None = None
        self.last_ckpt: Path | None = None
        if resumed is not None:
            self._load(resumed)
        from torch.utils.tensorboard import SummaryWriter

        cfg.save(self.run_dir / "config.json")
        self.env_cfg.save(self.run_dir / ENV_FILE)  # what DAgger ran in, teacher's fields too
        self.writer = SummaryWriter(str(self.run_dir / "tb"))

    def _check_draw_weights(self) -> None:
        """The teacher's weights too: a weighted family the student dropped is refused, not 1."""
        cfg = self.cfg
        hint = ""
        if cfg.clip_family_weights is None:  # inherited: say so, and how to override
            hint = (f"; the weights are the teacher's ({cfg.teacher}): give the student its "
                    "own with --set 'clip_family_weights={...}' ({} for none)")  # fmt: skip
        check_family_weights(self.env_cfg.clip_family_weights, self.lib.families, cfg.data, hint)

    def _ddim_steps(self) -> int:
        return 1 if self.cfg.net.kind == "mlp" else self.cfg.net.ddim_steps

    def _generator_art(self) -> Path | None:
        """The generator the latents come from: a shipped artifact as it is (its files are
        checked when it loads), else the run's generator exported once into this run."""
        cfg = self.cfg
        if cfg.generator is None:
            return None
        art = Path(cfg.generator)
        if not cfg.generator_artifact:
            art = self.run_dir / "latents" / "generator"
        if not (art / "manifest.json").is_file():
            export_generator(cfg.generator, art)
        self.generator_sha256 = generator_sha256(art)
        return art

    def _latents(self):
        cfg = self.cfg
        wants = cfg.latents != "encode" or cfg.needs_idle_latent
        art = self._generator_art() if wants else None
        gen = load_generator_runner(art) if art is not None else None
        if cfg.needs_idle_latent:
            self.idle = generate_idle_latents(
                gen, cfg.idle_prompt, cfg.idle_duration_s, cfg.idle_variants, cfg.seed
            )
        return build_latents(
            cfg.data, self.motions, self.ae, cfg.latents, gen, cfg.generated_variants, cfg.seed,
            self.lib.fps,
        )  # fmt: skip

    # ------------------------------------------------------------------ one iteration
    def iterate(self) -> dict:
        cfg, d = self.cfg, self.cfg.dagger
        t0 = time.perf_counter()
        beta = beta_at(self.iteration, d.beta_start, d.beta_end, d.beta_anneal_iters)
        try:
            roll = self.collector.collect(d.steps_per_env, beta)
        except NonFiniteRollout as e:
            self._stop(e.what, e.step, e.env)
        first: dict = {}
        if not self.normalized:
            s = self.buffer.stats(d.norm_std_floor)
            self.student.history_norm.set_stats(s["history_mean"], s["history_std"])
            self.student.cond_norm.set_stats(s["cond_mean"], s["cond_std"])
            self.normalized = True
        if self.probe is None:
            n = min(PROBE_SIZE, self.buffer.size)
            i = np.random.default_rng(cfg.seed + 11).choice(self.buffer.size, n, replace=False)
            self.probe = {
                "history": torch.from_numpy(self.buffer.history[i].copy()),
                "cond": torch.from_numpy(self.buffer.cond[i].copy()),
                "label": torch.from_numpy(self.buffer.label[i].copy()),
            }
            p0 = self.probe_loss()  # the untrained student on the same states
            first = {"loss/probe_initial": p0["loss"], "loss/probe_action_mse_initial":
                     p0["action_mse"]}  # fmt: skip
        try:
            loss = update(self.student, self.opt, self.buffer, d.updates_per_iter,
                          d.batch_size, d.max_grad_norm, self.rng, self.gen)  # fmt: skip
        except NonFiniteRollout as e:
            self._stop(e.what, e.step, e.env, phase="update")
        if not all(bool(torch.isfinite(p).all()) for p in self.student.parameters()):
            self._stop("student parameters", -1, -1, phase="update")
        t1 = time.perf_counter()
        self.iteration += 1
        probe = self.probe_loss()
        return {
            "iteration": self.iteration, "beta": beta, "loss/train": loss,
            "loss/probe": probe["loss"], "loss/probe_action_mse": probe["action_mse"],
            "rollout/action_mse": roll.label_mse, "rollout/teacher_share": roll.teacher_share,
            "episode/count": roll.episodes,
            "episode/fail_rate": roll.failures / roll.episodes if roll.episodes else None,
            "buffer/size": self.buffer.size, "buffer/added": self.buffer.added,
            "perf/env_steps_per_s": roll.steps / roll.seconds,
            "perf/iter_steps_per_s": roll.steps / (t1 - t0),
            "perf/env_steps": self.iteration * d.steps_per_env * self.env.n, **first,
        }  # fmt: skip

    def probe_loss(self) -> dict[str, float]:
        """Imitation loss on the fixed probe set (states of the first rollout)."""
        p = self.probe
        return imitation_loss(self.student, p["history"], p["cond"], p["label"],
                              self._ddim_steps(), self.cfg.seed)  # fmt: skip

    def _stop(self, what: str, step: int, env: int, phase: str = "rollout") -> None:
        where = f"iteration {self.iteration}, {phase} step {step}, environment {env}"
        last = str(self.last_ckpt) if self.last_ckpt else "none yet"
        raise TrainingStopped(
            f"non-finite {what} at {where}: training stopped; last good checkpoint: {last}"
        )

    # ------------------------------------------------------------------ checkpoints
    def save(self) -> None:
        c = self.collector
        state = {
            "iteration": self.iteration, "normalized": self.normalized,
            "student": self.student.state_dict(), "opt": self.opt.state_dict(),
            "buffer": self.buffer.state_dict(), "probe": self.probe,
            "env": self.env.state_dict(), "variant": c.variant.copy(),
            "collector_rng": c.rng.bit_generator.state, "rng": self.rng.bit_generator.state,
            "chunks": c.chunks.pending, "ensemble": c.ensemble and c.ensemble.state_dict(),
            "gen": self.gen.get_state(), "torch_rng": torch.get_rng_state(),
            "config": self.cfg.model_dump(mode="json"), "layout": layout_manifest(),
            "teacher_sha256": self.teacher_sha256,
        }  # fmt: skip
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        self.last_ckpt = ck.save_shared(
            self.ckpt_dir, self.iteration, state, 1, self.cfg.keep_checkpoints
        )

    def _resume_state(self) -> dict:
        """The newest checkpoint, refused if a teacher file changed since it was written."""
        info = ck.latest(self.ckpt_dir)
        if info is None:
            raise FileNotFoundError(f"{self.ckpt_dir}: no checkpoint to resume from")
        st = torch.load(ck.shared_path(self.ckpt_dir, int(info["iteration"])), weights_only=False)
        if "teacher_sha256" in st:  # checkpoints written before it was recorded: unchecked
            check_teachers_unchanged(st["teacher_sha256"], self.teacher_sha256, str(self.run_dir))
        return st

    def _load(self, st: dict) -> None:
        self.iteration, self.normalized = st["iteration"], st["normalized"]
        self.student.load_state_dict(st["student"])
        self.opt.load_state_dict(st["opt"])
        self.buffer.load_state_dict(st["buffer"])
        self.probe = st["probe"]
        self.env.load_state_dict(st["env"])
        self.collector.variant[:] = st["variant"]
        self.collector.rng.bit_generator.state = st["collector_rng"]
        self.collector.chunks.pending = st.get("chunks", [])  # samples waiting for labels
        if self.collector.ensemble is not None and st.get("ensemble") is not None:
            self.collector.ensemble.load_state_dict(st["ensemble"])
        self.rng.bit_generator.state = st["rng"]
        self.gen.set_state(st["gen"])
        torch.set_rng_state(st["torch_rng"])
        self.last_ckpt = ck.shared_path(self.ckpt_dir, self.iteration)

    def log(self, row: dict) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        with (self.run_dir / "metrics.jsonl").open("a") as f:
            f.write(json.dumps(row) + "\n")
        for k, v in row.items():
            if isinstance(v, (int, float)) and k != "iteration":
                self.writer.add_scalar(k, v, self.iteration)
        self.writer.flush()

    def finish(self) -> Path:
        p = self.run_dir / STUDENT_FILE
        ck.atomic_save(
            {"net": self.cfg.net.model_dump(mode="json"), "state_dict": self.student.state_dict(),
             "iteration": self.iteration, "layout": layout_manifest(),
             "train_config": self.cfg.model_dump(mode="json"), "data_hash": self.data_hash,
             "latent_sources": list(self.latents.sources) if self.latents else ["reference"],
             "generator_sha256": self.generator_sha256, "teacher_sha256": self.teacher_sha256},
            p,
        )  # fmt: skip
        return p

    def close(self) -> None:
        self.env.close()
        self.writer.close()


def _first_row(run_dir: Path) -> dict | None:
    """The run's first logged iteration (the untrained student's probe loss), which a
    resumed run reports its progress against."""
    log = run_dir / "metrics.jsonl"
    if not log.is_file():
        return None
    with log.open() as f:
        line = f.readline()
    return json.loads(line) if line.strip() else None


def run_train_student(
    cfg: StudentTrainConfig, resume: bool = False, progress: Progress | None = None
) -> dict:
    """Train (or continue) a student and export it; returns a summary."""
    stamps = policy_source_stamps()
    trainer = StudentTrainer(cfg, resume)
    row: dict = {}
    status, artifact, first = "finished", None, _first_row(trainer.run_dir) if resume else None
    try:
        with _Stop() as stop:
            while trainer.iteration < cfg.iterations:
                row = trainer.iterate()
                first = first or row
                trainer.log(row)
                if progress is not None:
                    progress(trainer.iteration, cfg.iterations, row)
                it = trainer.iteration
                if it % cfg.save_every == 0 or it == cfg.iterations or stop.flag:
                    trainer.save()
                if stop.flag:
                    status = "interrupted"
                    break
        final = trainer.finish() if status == "finished" else None
    finally:
        trainer.close()
    changed = changed_sources(stamps)
    if final is not None and cfg.export:
        artifact = _export(trainer.run_dir, changed)
    return {"status": status, "iteration": trainer.iteration, "run_dir": str(trainer.run_dir),
            "student": str(final) if final else None,
            "artifact": str(artifact) if artifact else None, "first": first or {},
            "last": row, "changed_sources": changed}  # fmt: skip


def _export(run_dir: Path, changed: list[str]) -> Path:
    """In this process, unless ``policies/`` changed since the run began (see
    ``fresh_export``)."""
    if changed:
        return export_in_fresh_process(run_dir)
    from train.student.export import export_student

    return export_student(run_dir)


__all__ = ["StudentTrainer", "TrainingStopped", "run_train_student", "student_env_config"]
