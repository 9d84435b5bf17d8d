"""Write deployable artifacts: TorchScript student, generator and decoder plus the manifest.

``export_artifact`` is what training calls with its trained modules; ``export_random`` (and
``rgd export --random``) writes an untrained artifact of a preset's sizes, for the daemon's
tests and for latency work. Every export checks eager vs TorchScript outputs before it
writes the manifest, and re-reads the result the way the daemon will.
"""

import copy
import datetime as dt
import json
import subprocess
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from policies.autoencoder import DecoderExport, MotionAutoencoder
from policies.config import (
    AutoencoderConfig,
    GeneratorConfig,
    StudentConfig,
)
from policies.generator import MaskedAutoregressiveGenerator
from policies.layers import count_parameters, randomize_zero_init_
from policies.manifest import (
    DECODER_FILE,
    GENERATOR_FILE,
    MANIFEST_FILE,
    SCHEMA_VERSION,
    STUDENT_FILE,
    check_files,
    check_manifest,
    read_manifest,
    robot_fields,
    sha256_file,
)
from policies.observation import FEATURE_FPS, LATENT_DIM
from policies.student import DiffusionStudent, MLPStudent, build_student
from policies.student_fast import fast_student
from policies.text_encoder import encoder_info
from sim.g1_facts import G1, G1Facts

MAX_ARTIFACT_BYTES = 50_000_000  # DESIGN: artifacts stay small (the encoder stays in its package)
PARITY_TOL = 1e-5
GENERATOR_TABLE_STEPS = (5, 10, 20)  # plus the configured count; ~0.3 MB each 10 rows


class ExportError(RuntimeError):
    """The modules could not be exported faithfully (parity, size, dimensions)."""


class GeneratorExport(nn.Module):
    """What ``generator.ts`` holds: the generator with its head's step tables precomputed
    (the step embedder is dropped) and the sampling entry points the runner calls."""

    mods: dict[int, Tensor]
    coefs: dict[int, Tensor]

    def __init__(self, gen: MaskedAutoregressiveGenerator, table_steps: list[int]):
        super().__init__()
        g = copy.deepcopy(gen).eval()
        with torch.no_grad():
            tables = {k: g.head.schedule(k) for k in table_steps}
        del g.head.mod_t, g.head.t_embed  # only the tables are needed at run time
        self.gen = g
        self.mods = {k: v[0].contiguous() for k, v in tables.items()}
        self.coefs = {k: v[1].contiguous() for k, v in tables.items()}
        self.token_dim, self.text_dim, self.max_tokens = gen.token_dim, gen.text_dim, gen.max_tokens

    @torch.jit.export
    def schedule(self, steps: int) -> tuple[Tensor, Tensor]:
        if steps not in self.mods:
            raise RuntimeError("sampler step count has no table in this artifact")
        return self.mods[steps], self.coefs[steps]

    @torch.jit.export
    def encode_condition(
        self, pooled: Tensor, ctx: Tensor, ctx_mask: Tensor, guided: bool
    ) -> tuple[Tensor, Tensor, Tensor]:
        return self.gen.encode_condition(pooled, ctx, ctx_mask, guided)

    @torch.jit.export
    def predict_length(self, pooled: Tensor) -> Tensor:
        return self.gen.predict_length(pooled)

    @torch.jit.export
    def fill(
        self,
        tokens: Tensor,
        known: Tensor,
        targets: Tensor,
        noise: Tensor,
        c: Tensor,
        ctx: Tensor,
        ctx_mask: Tensor,
        cfg: float,
        step_mods: Tensor,
        coef: Tensor,
    ) -> Tensor:
        return self.gen.fill(tokens, known, targets, noise, c, ctx, ctx_mask, cfg, step_mods, coef)

    @torch.jit.export
    def generate(
        self,
        pooled: Tensor,
        ctx: Tensor,
        ctx_mask: Tensor,
        noise: Tensor,
        order: Tensor,
        iterative: bool,
        cfg: float,
        steps: int,
        iterative_steps: int,
        first_chunk: int,
        chunk: int,
        temperature: float,
    ) -> Tensor:
        mods, coef = self.schedule(steps)
        return self.gen.generate(
            pooled,
            ctx,
            ctx_mask,
            noise,
            order,
            iterative,
            cfg,
            mods,
            coef,
            iterative_steps,
            first_chunk,
            chunk,
            temperature,
        )

    def forward(self, pooled: Tensor, ctx: Tensor, ctx_mask: Tensor, noise: Tensor) -> Tensor:
        """Temporal order with one token per chunk, guidance 1, the smallest table."""
        steps = min(self.mods.keys())
        order = torch.arange(noise.shape[0])
        return self.generate(pooled, ctx, ctx_mask, noise, order, False, 1.0, steps, 1, 1, 1, 1.0)


def _script(module: nn.Module) -> torch.jit.ScriptModule:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.script(module.eval())


def _save_and_reload(ts: torch.jit.ScriptModule, path: Path) -> torch.jit.ScriptModule:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(ts, str(path))
        return torch.jit.load(str(path), map_location="cpu").eval()


def _check_close(name: str, a: Tensor, b: Tensor, tol: float = PARITY_TOL) -> float:
    err = float((a - b).abs().max())
    scale = max(1.0, float(a.abs().max()))
    if not err <= tol * scale:
        raise ExportError(
            f"{name}: eager vs TorchScript differ by {err:.3g} (> {tol} x {scale:.3g})"
        )
    return err


def script_student(student: nn.Module, ddim_steps: int) -> torch.jit.ScriptModule:
    """TorchScript run-time form of a student (normalization baked in, DDIM tables)."""
    return _script(fast_student(student.eval(), ddim_steps))


def check_student_parity(student: nn.Module, ts: torch.jit.ScriptModule, seed: int = 0) -> float:
    """Max |eager - TorchScript| over the table step counts, batch 1 and 3."""
    g = torch.Generator().manual_seed(seed)
    worst = 0.0
    with torch.no_grad():
        for b in (1, 3):
            h = torch.randn(b, student.history_dim, generator=g)
            c = torch.randn(b, student.cond_dim, generator=g)
            n = torch.randn(b, student.action_dim, generator=g)
            for k in ts.table_steps():
                e = student.sample(h, c, n, k)
                worst = max(
                    worst,
                    _check_close(
                        f"{STUDENT_FILE} (steps {k}, batch {b})", e, ts.act_steps(h, c, n, k)
                    ),
                )
    return worst


def check_generator_parity(
    gen: MaskedAutoregressiveGenerator, ts: torch.jit.ScriptModule, seed: int = 0
) -> float:
    """Max |eager - TorchScript| of a short generation in both orders, with guidance."""
    g = torch.Generator().manual_seed(seed)
    n = min(6, gen.max_tokens)
    pooled = torch.randn(1, gen.text_dim, generator=g)
    ctx = torch.randn(1, 5, gen.text_dim, generator=g)
    mask = torch.tensor([[True, True, True, True, False]])
    noise = torch.randn(n, gen.token_dim, generator=g)
    perm = torch.randperm(n, generator=g)
    steps = gen.cfg.sampling_steps
    worst = 0.0
    with torch.no_grad():
        mods, coef = gen.head.schedule(steps)
        for it in (False, True):
            args = (pooled, ctx, mask, noise, perm, it, 2.0)
            tail = (gen.cfg.iterative_steps, 1, 2, 1.0)
            e = gen.generate(*args, mods, coef, *tail)
            s = ts.generate(*args, steps, *tail)
            worst = max(worst, _check_close(f"{GENERATOR_FILE} (iterative={it})", e, s))
    return worst


def _code_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cfg_dump(module: nn.Module) -> dict[str, Any]:
    cfg = getattr(module, "cfg", None)
    return cfg.model_dump(mode="json") if cfg is not None else {}


def _student_info(student: nn.Module, ts: torch.jit.ScriptModule) -> dict[str, Any]:
    cfg: StudentConfig = student.cfg
    return {
        "kind": cfg.kind,
        "condition": "reference" if cfg.kind == "explicit" else "latent",
        "condition_dim": cfg.cond_dim,
        "parameters": count_parameters(student),
        "table_steps": list(ts.table_steps()),
        "config": _cfg_dump(student),
    }


def _generator_info(
    gen: MaskedAutoregressiveGenerator, table_steps: list[int], overrides: dict[str, Any]
) -> dict[str, Any]:
    c: GeneratorConfig = gen.cfg
    info = {
        "parameters": count_parameters(gen),
        "token_dim": c.token_dim,
        "max_tokens": c.max_tokens,
        "objective": c.objective,
        "sampler": c.sampler,
        "sampling_steps": c.sampling_steps,
        "table_steps": table_steps,
        "cfg_scale": c.cfg_scale,
        "temperature": c.temperature,
        "order": c.order,
        "iterative_steps": c.iterative_steps,
        "first_chunk_tokens": c.first_chunk_tokens,
        "chunk_tokens": c.chunk_tokens,
        "config": _cfg_dump(gen),
    }
    unknown = set(overrides) - set(info) - {"config", "parameters", "table_steps"}
    if unknown:
        raise ExportError(f"generation settings: unknown keys {sorted(unknown)}")
    info.update(overrides)
    if info["sampling_steps"] not in table_steps:
        raise ExportError(
            f"generation settings: sampling_steps {info['sampling_steps']} has no table"
        )
    return info


def _clear(out: Path) -> None:
    for name in (STUDENT_FILE, GENERATOR_FILE, DECODER_FILE, MANIFEST_FILE):
        (out / name).unlink(missing_ok=True)


def _write_student(
    out: Path, student_module: DiffusionStudent | MLPStudent, ddim_steps: int | None, facts
) -> tuple[int, dict[str, Any]]:
    """``student.ts`` (parity-checked); returns its run-time DDIM steps and manifest section."""
    student_module.eval()
    steps = ddim_steps or student_module.cfg.ddim_steps
    if isinstance(student_module, MLPStudent):
        steps = 1  # no diffusion: one forward pass
    elif not 1 <= steps <= student_module.cfg.train_timesteps:
        raise ExportError(f"ddim_steps {steps} outside [1, {student_module.cfg.train_timesteps}]")
    if student_module.cfg.history_dim != robot_fields(facts)["history_dim"]:
        raise ExportError("student history_dim differs from the observation layout")
    st = script_student(student_module, steps)
    st = _save_and_reload(st, out / STUDENT_FILE)
    check_student_parity(student_module, st)
    return steps, _student_info(student_module, st)


def _write_manifest(
    out: Path,
    sections: dict[str, Any],
    files: list[str],
    *,
    name: str,
    training_config: dict[str, Any] | None,
    data_hash: str,
    code_commit: str | None,
    metrics: dict[str, Any] | None,
    facts: G1Facts,
    max_bytes: int | None,
) -> Path:
    """The manifest over ``files`` (already in ``out``), then the size limit and a read-back
    the way the daemon reads it."""
    manifest = {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "created_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        **robot_fields(facts),
        **sections,
        "training_config": training_config or {},
        "data_hash": data_hash,
        "code_commit": code_commit if code_commit is not None else _code_commit(),
        "metrics": metrics or {},
        "files": {f: sha256_file(out / f) for f in files},
    }
    (out / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    total = sum((out / f).stat().st_size for f in [*files, MANIFEST_FILE])
    if max_bytes is not None and total > max_bytes:
        raise ExportError(f"artifact is {total / 1e6:.1f} MB > {max_bytes / 1e6:.0f} MB")
    m = read_manifest(out)  # read back the way the daemon does
    check_manifest(m, facts)
    check_files(m, out)
    return out


def export_artifact(
    out_dir: str | Path,
    student_module: DiffusionStudent | MLPStudent,
    generator_module: MaskedAutoregressiveGenerator,
    decoder_module: MotionAutoencoder | None = None,
    *,
    name: str,
    ddim_steps: int | None = None,
    generation: dict[str, Any] | None = None,
    training_config: dict[str, Any] | None = None,
    data_hash: str = "",
    code_commit: str | None = None,
    metrics: dict[str, Any] | None = None,
    facts: G1Facts = G1,
    max_bytes: int | None = MAX_ARTIFACT_BYTES,
) -> Path:
    """Export trained modules to ``out_dir`` (``student.ts``, ``generator.ts``, optional
    ``decoder.ts``, ``manifest.json``) and return the directory.

    ``ddim_steps``: the student's run-time DDIM steps (default: its config's).
    ``generation``: overrides of the generator's sampling settings recorded in the manifest
    (``cfg_scale``, ``sampling_steps``, ``order``, ``chunk_tokens``, ...).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _clear(out)
    generator_module.eval()
    steps, student_info = _write_student(out, student_module, ddim_steps, facts)

    gsteps = sorted({*GENERATOR_TABLE_STEPS, generator_module.cfg.sampling_steps})
    gsteps = [k for k in gsteps if k <= generator_module.cfg.train_timesteps]
    gen_info = _generator_info(generator_module, gsteps, generation or {})
    gt = _save_and_reload(_script(GeneratorExport(generator_module, gsteps)), out / GENERATOR_FILE)
    check_generator_parity(generator_module, gt)

    dec_info = None
    if decoder_module is not None:
        decoder_module.eval()
        dexp = DecoderExport(decoder_module)
        dt_mod = _save_and_reload(_script(dexp), out / DECODER_FILE)
        z = torch.randn(1, 3, decoder_module.latent_dim, generator=torch.Generator().manual_seed(0))
        with torch.no_grad():
            _check_close(DECODER_FILE, dexp(z), dt_mod(z))
        dec_info = {
            "parameters": count_parameters(decoder_module.decoder),
            "feature_dim": decoder_module.feature_dim,
            "feature_fps": FEATURE_FPS,
            "downsample": decoder_module.downsample,
            "output": "raw",
            "config": _cfg_dump(decoder_module),
        }

    files = [STUDENT_FILE, GENERATOR_FILE] + ([DECODER_FILE] if dec_info else [])
    sections = {"ddim_steps": steps, "student": student_info, "generator": gen_info,
                "decoder": dec_info, "text_encoder": encoder_info()}  # fmt: skip
    return _write_manifest(
        out, sections, files, name=name, training_config=training_config, data_hash=data_hash,
        code_commit=code_commit, metrics=metrics, facts=facts, max_bytes=max_bytes,
    )  # fmt: skip


def language_of(art_dir: str | Path, facts: G1Facts = G1) -> dict[str, Any]:
    """The raw manifest of an artifact whose language side (``generator.ts``, ``decoder.ts``)
    is to be reused, after the daemon's checks (robot facts, every file's sha256): a corrupt
    or foreign artifact is refused here, naming the field or file."""
    src = Path(art_dir)
    m = read_manifest(src)
    check_manifest(m, facts)
    check_files(m, src)
    return json.loads((src / MANIFEST_FILE).read_text())


def export_with_language(
    out_dir: str | Path,
    student_module: DiffusionStudent | MLPStudent,
    language_dir: str | Path,
    *,
    name: str,
    ddim_steps: int | None = None,
    training_config: dict[str, Any] | None = None,
    data_hash: str = "",
    code_commit: str | None = None,
    metrics: dict[str, Any] | None = None,
    facts: G1Facts = G1,
    max_bytes: int | None = MAX_ARTIFACT_BYTES,
) -> Path:
    """A new student beside the language side of an existing artifact: ``generator.ts`` and
    ``decoder.ts`` are copied byte for byte with their manifest sections (and the text
    encoder's), so a student trained on that generator's latents ships with it without the
    runs it was trained from."""
    import shutil

    src, out = Path(language_dir), Path(out_dir)
    if out.resolve() == src.resolve():
        raise ExportError(f"{out}: the new artifact cannot overwrite its language source")
    lang = language_of(src, facts)
    out.mkdir(parents=True, exist_ok=True)
    _clear(out)
    steps, student_info = _write_student(out, student_module, ddim_steps, facts)
    files = [STUDENT_FILE, GENERATOR_FILE]
    shutil.copyfile(src / GENERATOR_FILE, out / GENERATOR_FILE)
    if lang.get("decoder"):
        shutil.copyfile(src / DECODER_FILE, out / DECODER_FILE)
        files.append(DECODER_FILE)
    sections = {"ddim_steps": steps, "student": student_info, "generator": lang["generator"],
                "decoder": lang.get("decoder"), "text_encoder": lang["text_encoder"]}  # fmt: skip
    return _write_manifest(
        out, sections, files, name=name, training_config=training_config, data_hash=data_hash,
        code_commit=code_commit, metrics=metrics, facts=facts, max_bytes=max_bytes,
    )  # fmt: skip


def random_modules(
    preset: str = "default", seed: int = 0, feature_dim: int = 263, student: str = "diffusion"
) -> tuple[nn.Module, MaskedAutoregressiveGenerator, MotionAutoencoder]:
    """Untrained student (of kind ``student``: diffusion, mlp or explicit), generator and
    autoencoder of a preset, with seeded weights."""
    from rgd.config import preset as get_preset

    torch.manual_seed(seed)
    scfg = get_preset("net.student", preset)
    if scfg.kind != student:
        scfg = type(scfg).model_validate({**scfg.model_dump(), "kind": student})
    gcfg = get_preset("net.generator", preset)
    acfg = get_preset("net.autoencoder", preset, feature_dim=feature_dim)
    assert isinstance(scfg, StudentConfig) and isinstance(gcfg, GeneratorConfig)
    assert isinstance(acfg, AutoencoderConfig) and acfg.latent_dim == LATENT_DIM
    student = randomize_zero_init_(build_student(scfg), seed)
    with torch.no_grad():  # gentle random actions (|a| ~ 0.1, i.e. ~0.03 rad offsets)
        for p in _output_parameters(student):
            p.mul_(0.1)
    gen = randomize_zero_init_(MaskedAutoregressiveGenerator(gcfg), seed + 1)
    ae = randomize_zero_init_(MotionAutoencoder(acfg), seed + 2)
    return student, gen, ae


def _output_parameters(student: nn.Module) -> list[nn.Parameter]:
    if isinstance(student, DiffusionStudent):
        return [*student.out.parameters(), student.out_c.weight, student.out_t.weight]
    last = [m for m in student.modules() if isinstance(m, nn.Linear)][-1]
    return list(last.parameters())


def export_random(
    out_dir: str | Path,
    seed: int = 0,
    name: str = "random",
    preset: str = "default",
    student: str = "diffusion",
) -> Path:
    """An untrained artifact of the preset's sizes (``rgd export --random``); ``student``
    picks the student kind (``explicit``: the explicit-reference student, for
    ``rgd serve --pipeline explicit``). Same seed, same generator and decoder weights."""
    st, gen, ae = random_modules(preset, seed, student=student)
    return export_artifact(
        out_dir,
        st,
        gen,
        ae,
        name=name,
        training_config={"random": True, "seed": seed, "preset": preset, "student": student},
        data_hash="none",
        metrics={},
    )
