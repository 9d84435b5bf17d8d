"""Training and evaluation configs of the language side, with presets.

Kinds (never ``net.*``, which holds the network sizes these configs embed):
``train.autoencoder``, ``train.generator``, ``train.evaluator``, ``train.all_language`` and
``eval.generation``; each has ``quick`` (a couple of minutes on tiny data, for CI),
``default`` (what trains well on 2 CPU cores within a session) and ``paper`` (the paper's and
MARDM's recipe: 16-block diffusion head, AdamW, warm-up, EMA of the weights).

``batch_size`` is always the *global* batch: under torchrun each rank gets
``batch_size / world`` samples of the same global batch, so a run's result does not depend on
how many processes computed it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from policies.config import AutoencoderConfig, GeneratorConfig
from rgd.config import RgdConfig, preset, register_preset
from train.data.heldout import ExcludeFamilies, FamilyName

# fields that may differ between a checkpoint's config and the run resuming it: they change
# how long or how visibly a run goes, never what a step computes
RESUMABLE_FIELDS = frozenset(
    {"steps", "checkpoint_every", "keep_checkpoints", "log_every", "val_every", "threads"}
)


class TrainCommon(RgdConfig):
    """What every language trainer shares: data, run folder, optimizer, schedule, loop."""

    data: str | None = Field(
        None,
        description="Dataset folder (HumanML3D or MotionMillion layout, or a `rgd data build` "
        "output holding humanml3d/); unset: rgd-synth of the preset, built if missing.",
    )
    synth_preset: Literal["quick", "default"] = Field(
        "default", description="rgd-synth preset built when no --data is given."
    )
    exclude_families: ExcludeFamilies = ()
    out: str = Field("runs/language", description="Run folder (config, checkpoints, logs).")
    seed: int = Field(0, ge=0, description="Seed of initialization, batches and noise.")
    steps: int = Field(1000, ge=1, description="Optimizer steps in total (count).")
    batch_size: int = Field(64, ge=1, description="Global batch (samples per step, all ranks).")
    lr: float = Field(2e-4, gt=0.0, le=1.0, description="Peak learning rate (AdamW).")
    betas: tuple[float, float] = Field((0.9, 0.99), description="AdamW betas.")
    weight_decay: float = Field(0.0, ge=0.0, description="AdamW decoupled weight decay.")
    warmup_steps: int = Field(500, ge=0, description="Linear learning-rate warm-up [steps].")
    lr_schedule: Literal["cosine", "step", "constant"] = Field(
        "cosine", description="After warm-up: cosine decay, step decay, or constant."
    )
    lr_min_ratio: float = Field(
        0.05, ge=0.0, le=1.0, description="Cosine floor as a fraction of the peak rate."
    )
    lr_milestones: tuple[int, ...] = Field(
        (), description="Step schedule: steps at which the rate is multiplied by lr_decay."
    )
    lr_decay: float = Field(0.1, gt=0.0, le=1.0, description="Step schedule factor.")
    grad_clip: float = Field(1.0, ge=0.0, description="Gradient-norm clip (0: off).")
    ema_decay: float = Field(
        0.0, ge=0.0, lt=1.0, description="EMA of the weights per step (0: off); exported."
    )
    checkpoint_every: int = Field(500, ge=1, description="Checkpoint period [steps].")
    keep_checkpoints: int = Field(2, ge=1, description="Checkpoints kept on disk (count).")
    log_every: int = Field(25, ge=1, description="Log / TensorBoard period [steps].")
    val_every: int = Field(500, ge=0, description="Validation period [steps] (0: off).")
    threads: int = Field(1, ge=1, le=64, description="Torch intra-op threads per process.")
    device: Literal["auto", "cpu", "cuda"] = Field(
        "auto", description="auto: the rank's GPU when CUDA is available, else CPU."
    )


class AutoencoderTrainConfig(TrainCommon):
    """``rgd train autoencoder``: the causal motion AE on random windows of the clips."""

    out: str = Field("runs/autoencoder", description="Run folder.")
    net: AutoencoderConfig = Field(default_factory=AutoencoderConfig, description="Network.")
    window_frames: int = Field(
        64, ge=4, le=1024, description="Training window [frames at the data rate, x4]."
    )
    val_clips: int = Field(64, ge=1, description="Validation clips (count, val split).")
    stats_clips: int = Field(
        2000, ge=1, description="Training clips encoded for the latent mean/std (count)."
    )

    @model_validator(mode="after")
    def _check_window(self):
        if self.window_frames % self.net.downsample:
            raise ValueError(
                f"window_frames {self.window_frames} is not a multiple of {self.net.downsample}"
            )
        return self


class GeneratorTrainConfig(TrainCommon):
    """``rgd train generator``: the masked-autoregressive generator on cached AE latents."""

    out: str = Field("runs/generator", description="Run folder.")
    autoencoder: str = Field(
        "runs/autoencoder", description="Trained autoencoder run (its model.pt encodes the data)."
    )
    net: GeneratorConfig = Field(default_factory=GeneratorConfig, description="Network.")
    latent_offsets: int = Field(
        2,
        ge=1,
        le=4,
        description="Frame offsets 0..k-1 at which each clip is encoded (augmentation; k <= 4).",
    )
    text_max_tokens: int = Field(
        32, ge=4, le=128, description="Sentence-encoder tokens kept (cross-attention only)."
    )
    caption_typo_prob: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Share of training rows whose caption is swapped for a misspelled copy "
        "(1-2 letter edits; 0: off). Validation stays clean.",
    )
    caption_typo_variants: int = Field(
        4, ge=1, le=32, description="Misspelled copies per training caption (fixed per seed)."
    )


class EvaluatorNetConfig(RgdConfig):
    """Text and motion encoders of the evaluator (Guo et al.'s design over MiniLM tokens)."""

    embed_dim: int = Field(512, ge=8, description="Shared embedding size.")
    text_hidden: int = Field(256, ge=8, description="Text bi-GRU width over MiniLM tokens.")
    motion_hidden: int = Field(512, ge=8, description="Motion bi-GRU width.")
    conv_width: int = Field(512, ge=8, description="Motion conv encoder width (4x down).")
    dropout: float = Field(0.1, ge=0.0, lt=1.0, description="Dropout in both encoders.")
    max_frames: int = Field(
        200, ge=8, description="Longest motion seen [frames] (longer clips are cropped)."
    )
    drop_foot_contacts: bool = Field(
        True, description="Leave out HumanML3D's 4 foot-contact values (Guo et al. do)."
    )
    temperature: float = Field(0.07, gt=0.0, le=1.0, description="InfoNCE temperature.")
    negative_threshold: float = Field(
        0.9,
        gt=0.0,
        le=1.0,
        description="Captions this similar (MiniLM cosine) are not used as negatives.",
    )


class EvaluatorTrainConfig(TrainCommon):
    """``rgd train evaluator``: contrastive text-motion encoders for the metrics."""

    out: str = Field("runs/evaluator", description="Run folder.")
    net: EvaluatorNetConfig = Field(default_factory=EvaluatorNetConfig, description="Network.")
    text_max_tokens: int = Field(32, ge=4, le=128, description="MiniLM tokens kept per text.")


class EvalGenerationConfig(RgdConfig):
    """``rgd eval generation``: Guo et al.'s metrics of a generator with a trained evaluator."""

    generator: str = Field(..., description="Generator run folder.")
    evaluator: str = Field(..., description="Evaluator run folder.")
    data: str | None = Field(None, description="Dataset (unset: the generator's).")
    split: str = Field("test", description="Split evaluated.")
    reference_split: str = Field(
        "val",
        description="GT split whose statistics FID compares against (a disjoint split, so the "
        "GT row is a real floor; falls back to train if missing).",
    )
    out: str | None = Field(None, description="Output folder (unset: GENERATOR/eval).")
    replications: int = Field(20, ge=1, description="Replications (95% interval over them).")
    r_batch: int = Field(32, ge=2, description="R-precision / MM-Dist pool size.")
    diversity_pairs: int = Field(300, ge=1, description="Pairs for Diversity.")
    mm_texts: int = Field(100, ge=0, description="MultiModality: texts (0: skip).")
    mm_repeats: int = Field(30, ge=2, description="MultiModality: motions per text.")
    mm_pairs: int = Field(10, ge=1, description="MultiModality: pairs per text.")
    gen_batch: int = Field(64, ge=1, description="Prompts generated together.")
    max_items: int | None = Field(None, ge=1, description="Evaluate at most this many clips.")
    cfg_scale: float | None = Field(None, ge=0.0, description="Guidance (unset: config's).")
    sampling_steps: int | None = Field(None, ge=1, description="Head steps (unset: config's).")
    temperature: float | None = Field(
        None, gt=0.0, le=2.0, description="Initial noise scale of the head (unset: config's)."
    )
    order: Literal["temporal", "iterative"] | None = Field(
        None,
        description="Unmasking order: temporal (the daemon's streaming) or iterative (MAR's "
        "random order in a few passes; unset: config's).",
    )
    generalization: bool = Field(True, description="Also score the generalization set.")
    generalization_samples: int = Field(3, ge=1, description="Motions per open-ended prompt.")
    render: int = Field(0, ge=0, description="Gallery: prompts rendered as MP4 (0: none).")
    seed: int = Field(0, ge=0, description="Seed of captions, batches and noise.")
    threads: int = Field(2, ge=1, le=64, description="Torch intra-op threads.")


class AllLanguageConfig(RgdConfig):
    """``rgd train all-language``: AE -> generator -> evaluator -> evaluation -> artifact."""

    preset: Literal["quick", "default", "paper"] = Field("default", description="Preset.")
    data: str | None = Field(None, description="Dataset folder (unset: rgd-synth).")
    out: str = Field("runs/language", description="Folder of the runs and the artifact.")
    seed: int = Field(0, ge=0, description="Seed of every stage.")
    replications: int | None = Field(None, ge=1, description="Eval replications (preset's).")
    render: int = Field(0, ge=0, description="Gallery MP4s written by the evaluation.")
    threads: int = Field(1, ge=1, le=64, description="Torch intra-op threads.")
    exclude_families: tuple[FamilyName, ...] = Field(
        (),
        description="Motion families the autoencoder and generator never see (held-out "
        "generalization); the evaluator, the instrument, is trained on every family.",
    )


# ---- presets ---------------------------------------------------------------------------------


def _net(kind: str, name: str, **kw):
    import policies.config  # noqa: F401  (registers the net presets)

    return preset(kind, name, **kw)


@register_preset("train.autoencoder", "quick")
def _ae_quick() -> AutoencoderTrainConfig:
    return AutoencoderTrainConfig(
        synth_preset="quick",
        net=_net("net.autoencoder", "quick"),
        steps=300,
        batch_size=32,
        lr=1e-3,
        warmup_steps=30,
        checkpoint_every=100,
        log_every=10,
        val_every=100,
        val_clips=16,
        stats_clips=200,
    )


@register_preset("train.autoencoder", "default")
def _ae_default() -> AutoencoderTrainConfig:
    return AutoencoderTrainConfig(
        net=_net("net.autoencoder", "default"),
        steps=1500,
        batch_size=32,
        lr=4e-4,
        warmup_steps=200,
        checkpoint_every=500,
        log_every=25,
        val_every=500,
    )


@register_preset("train.autoencoder", "paper")
def _ae_paper() -> AutoencoderTrainConfig:
    # MARDM's AE: AdamW (0.9, 0.99), lr 2e-4 with warm-up, batch 256 windows of 64 frames
    return AutoencoderTrainConfig(
        net=_net("net.autoencoder", "paper"),
        steps=100_000,
        batch_size=256,
        lr=2e-4,
        warmup_steps=1000,
        lr_schedule="step",
        lr_milestones=(50_000, 80_000),
        lr_decay=0.1,
        grad_clip=0.0,
        checkpoint_every=2000,
        val_every=2000,
    )


@register_preset("train.generator", "quick")
def _gen_quick() -> GeneratorTrainConfig:
    return GeneratorTrainConfig(
        synth_preset="quick",
        net=_net("net.generator", "quick"),
        steps=300,
        batch_size=32,
        lr=1e-3,
        warmup_steps=30,
        ema_decay=0.95,
        latent_offsets=1,
        checkpoint_every=100,
        log_every=10,
        val_every=100,
    )


@register_preset("train.generator", "default")
def _gen_default() -> GeneratorTrainConfig:
    # net.generator default narrowed for 2 shared CPU cores: a 192-wide transformer and a
    # 128-wide head (still 16 blocks) with one noise draw per token. The full default (256,
    # 192-wide head, 4 draws) costs ~10x more per step, mostly the AdaLN modulations of every
    # head row, which would leave too few steps in a session.
    # Cross-attention to MiniLM's token states (not only the pooled embedding in AdaLN): at
    # 2 500 steps R@3 0.986 against 0.691 without, FID 0.111 against 0.157, generalization
    # 0.64 against 0.38, at 13 % fewer samples/s (docs/language_results.md).
    # Guidance 2 (not 3): FID 0.090 against 0.098 at the same R@3. Misspelled captions in 30 %
    # of the rows: generalization 0.71 against 0.63 (typos 0.74 against 0.45), FID 0.114
    # against 0.098 at guidance 3 (both at 2 500 steps, docs/language_results.md).
    net = _net("net.generator", "default", width=192, head_width=128, head_batch_mul=1,
               cross_attention=True, cfg_scale=2.0)  # fmt: skip
    return GeneratorTrainConfig(
        net=net,
        caption_typo_prob=0.3,
        steps=5000,
        batch_size=32,
        lr=3e-4,
        warmup_steps=500,
        ema_decay=0.999,
        latent_offsets=2,
        checkpoint_every=500,
        log_every=25,
        val_every=1000,
    )


@register_preset("train.generator", "paper")
def _gen_paper() -> GeneratorTrainConfig:
    # MARDM: AdamW lr 2e-4, batch 64, 2000 warm-up iterations, x0.1 at 50k, EMA of the
    # weights (MAR's 0.9999), head batch x4, 16-block head (net.generator paper)
    return GeneratorTrainConfig(
        net=_net("net.generator", "paper"),
        steps=200_000,
        batch_size=64,
        lr=2e-4,
        warmup_steps=2000,
        lr_schedule="step",
        lr_milestones=(50_000,),
        lr_decay=0.1,
        ema_decay=0.9999,
        grad_clip=0.0,
        latent_offsets=4,
        checkpoint_every=2000,
        val_every=5000,
    )


@register_preset("train.evaluator", "quick")
def _ev_quick() -> EvaluatorTrainConfig:
    net = EvaluatorNetConfig(embed_dim=128, text_hidden=64, motion_hidden=128, conv_width=128)
    return EvaluatorTrainConfig(
        synth_preset="quick",
        net=net,
        steps=300,
        batch_size=32,
        lr=1e-3,
        warmup_steps=30,
        checkpoint_every=100,
        log_every=10,
        val_every=100,
    )


@register_preset("train.evaluator", "default")
def _ev_default() -> EvaluatorTrainConfig:
    net = EvaluatorNetConfig(embed_dim=256, text_hidden=128, motion_hidden=192, conv_width=192)
    return EvaluatorTrainConfig(
        net=net,
        steps=1500,
        batch_size=64,
        lr=3e-4,
        warmup_steps=300,
        checkpoint_every=500,
        log_every=25,
        val_every=500,
    )


@register_preset("train.evaluator", "paper")
def _ev_paper() -> EvaluatorTrainConfig:
    # Guo et al.: 512-d embeddings, 1024-wide motion GRU, Adam 1e-4, batches of 32
    net = EvaluatorNetConfig(embed_dim=512, text_hidden=512, motion_hidden=1024, conv_width=512)
    return EvaluatorTrainConfig(
        net=net,
        steps=60_000,
        batch_size=32,
        lr=1e-4,
        warmup_steps=1000,
        checkpoint_every=2000,
        val_every=2000,
    )


def _eval(**kw) -> EvalGenerationConfig:
    return EvalGenerationConfig(generator="runs/generator", evaluator="runs/evaluator", **kw)


@register_preset("eval.generation", "quick")
def _eval_quick() -> EvalGenerationConfig:
    return _eval(replications=2, mm_texts=8, mm_repeats=4, mm_pairs=2, generalization_samples=1)


@register_preset("eval.generation", "default")
def _eval_default() -> EvalGenerationConfig:
    return _eval(replications=20, mm_texts=100, mm_repeats=10, mm_pairs=5)


@register_preset("eval.generation", "paper")
def _eval_paper() -> EvalGenerationConfig:
    return _eval(replications=20, mm_texts=100, mm_repeats=30, mm_pairs=10)


for _name in ("quick", "default", "paper"):
    register_preset("train.all_language", _name)(lambda n=_name: AllLanguageConfig(preset=n))


def default_data_dir(synth_preset: str) -> str:
    """Where a run without ``--data`` finds (or builds) rgd-synth (relative to the cwd)."""
    return f"runs/rgd-synth-{synth_preset}"
