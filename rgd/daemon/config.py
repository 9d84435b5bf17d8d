"""Configuration of ``rgd serve``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rgd.config import RgdConfig
from rgd.protocol import DEFAULT_LCM_URL


class SafetyConfig(RgdConfig):
    """Bounds whose violation sends the daemon to damping (with the reason)."""

    stale_ticks: float = Field(
        3.0, gt=0.0, le=50.0, description="Lowstate older than this many control ticks is stale."
    )
    fall_tilt_rad: float = Field(
        1.0,
        gt=0.1,
        le=3.0,
        description="Pelvis tilt (IMU) beyond which the robot has fallen [rad].",
    )
    joint_limit_margin_rad: float = Field(
        0.1,
        ge=0.0,
        le=1.0,
        description="Measured q beyond the joint range by this much faults [rad].",
    )
    velocity_limit_scale: float = Field(
        1.0, gt=0.0, le=3.0, description="Measured |dq| above this multiple of the limit faults."
    )
    torque_saturation_ticks: int = Field(
        25,
        ge=1,
        description="Consecutive control ticks with a joint at its effort limit that fault.",
    )
    watchdog_ticks: float = Field(
        5.0,
        gt=1.0,
        le=100.0,
        description="A gap between control ticks longer than this many periods faults (the "
        "loop stalled; the robot's motor timeout has likely fired).",
    )
    max_dq_des_per_tick: float = Field(
        0.25, gt=0.0, le=3.0, description="Largest change of any q_des between ticks [rad]."
    )
    damping_burst_ticks: int = Field(
        10, ge=3, le=500, description="Damping commands sent on every exit path [ticks]."
    )
    motor_mode_grace_ticks: int = Field(
        10,
        ge=1,
        description="Ticks after we start commanding before the robot reporting damping faults.",
    )


class ServeConfig(RgdConfig):
    """``rgd serve``: the fixed-rate controller over LCM."""

    artifacts: str = Field("artifacts/default", description="Artifact directory to load.")
    pipeline: Literal["latent", "explicit"] = Field(
        "latent",
        description="latent: the student tracks the generator's latent tokens (no decoding, "
        "no retargeting); explicit: decode the latents to human motion, retarget it to the G1 "
        "and let an explicit-reference student track it (needs such an artifact).",
    )
    retarget: Literal["fast", "phc"] = Field(
        "fast",
        description="Explicit pipeline: retargeting setting (fast: mink IK; phc: the "
        "1000-iteration whole-clip optimisation).",
    )
    rate_hz: float = Field(50.0, ge=10.0, le=500.0, description="Control loop rate [Hz].")
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (UDP multicast).")
    log_dir: str | None = Field(
        None, description="Record the session (LCM event log + per-tick timings) here."
    )
    sim: bool = Field(False, description="Start `rgd sim` as a child on the same URL.")
    sim_args: tuple[str, ...] = Field(
        (), description="Extra arguments for the `rgd sim` child (with --sim)."
    )
    idle_control: Literal["stand", "policy"] = Field(
        "stand",
        description="What holds the robot in IDLE (before and after each motion): stand (ramp "
        "to home and hold it at the stand gains, as the start-up does) or policy (the student "
        "on the idle prompt's latent, only for a student trained to stand on it).",
    )
    idle_prompt: str = Field(
        "stand still", description="Prompt whose latent drives IDLE with --idle-control policy."
    )
    idle_duration_s: float = Field(
        4.0, gt=0.0, le=30.0, description="Length of the idle latent [s]."
    )
    settle_max_s: float = Field(
        2.0,
        ge=0.0,
        le=10.0,
        description="After a motion's last token the student keeps balancing (settle phase) "
        "for up to this long [s] until the robot is still, then IDLE takes over (a stiff ramp "
        "to home from a robot still moving can tip it over); 0: hand over at once.",
    )
    settle_latent: Literal["idle", "last"] = Field(
        "idle",
        description="What the student balances on in the settle phase: the idle prompt's "
        "latent (stand still), or the motion's last token held (it tends to go on with the "
        "motion: more falls in bench/handover.py).",
    )
    settle_gyro_rad_s: float = Field(
        0.3, gt=0.0, le=10.0, description="Still: body rate below this [rad/s] ..."
    )
    settle_still_s: float = Field(
        0.3, ge=0.0, le=5.0, description="... for this long [s] ends the settle phase."
    )
    stand_ramp_speed: float = Field(
        0.5,
        gt=0.05,
        le=5.0,
        description="Stand-up ramp speed of the joint with the largest error [rad/s].",
    )
    stand_min_s: float = Field(1.0, ge=0.0, le=10.0, description="Shortest stand-up ramp [s].")
    stand_settle_s: float = Field(
        0.5, ge=0.0, le=10.0, description="Hold at home after the ramp [s]."
    )
    queue_size: int = Field(4, ge=1, le=64, description="Prompts waiting for the generator.")
    prompt_max_chars: int = Field(500, ge=1, le=10000, description="Longest prompt accepted.")
    prompt_rate_hz: float = Field(
        5.0, gt=0.0, le=1000.0, description="Sustained prompt rate accepted [1/s]."
    )
    prompt_burst: int = Field(10, ge=1, le=1000, description="Prompt burst accepted.")
    max_duration_s: float = Field(30.0, gt=0.0, le=600.0, description="Longest motion [s].")
    noise: str = Field(
        "zero", pattern="^(zero|gaussian)$", description="DDIM start noise: zero or gaussian."
    )
    seed: int = Field(0, ge=0, description="Seed for generator and student noise.")
    status_hz: float = Field(10.0, gt=0.0, le=100.0, description="Status publish rate [Hz].")
    startup_listen_s: float = Field(
        0.5, ge=0.0, le=10.0, description="Listen for another controller before starting [s]."
    )
    cpu: int | None = Field(None, ge=0, description="Pin the control loop to this CPU.")
    generator_sched: Literal["idle", "normal"] = Field(
        "idle",
        description="Scheduling of the generator process, which must never take CPU from the "
        "control loop or the robot: idle (SCHED_IDLE, it runs only on CPU time nothing else "
        "wants) or normal (SCHED_OTHER at --generator-nice, for a machine so busy that an "
        "idle-class generator would starve).",
    )
    generator_nice: int = Field(
        10,
        ge=0,
        le=19,
        description="Nice increment of the generator process with --generator-sched normal.",
    )
    first_token_timeout_s: float = Field(
        10.0,
        gt=0.0,
        le=600.0,
        description="Drop (event preempted, with the reason) a prompt the generator has given "
        "no token for in this long [s]: an idle-class generator on a saturated machine.",
    )
    rt_priority: int | None = Field(
        None, ge=1, le=99, description="SCHED_FIFO priority for the loop (where permitted)."
    )
    wait_state_timeout_s: float | None = Field(
        None, gt=0.0, description="Give up if no lowstate arrives in this long [s]."
    )
    duration_s: float | None = Field(None, gt=0.0, description="Stop after this long [s].")
    safety: SafetyConfig = Field(default_factory=SafetyConfig, description="Safety bounds.")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz
