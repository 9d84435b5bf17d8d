"""Configuration of the tracking environment: simulation, CAS, termination curriculum,
domain randomization and the reward table of DESIGN.md ("Training the teacher")."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from rgd.config import RgdConfig
from sim.config import G1SimConfig

# a draw-weight multiplier per motion family name (a family not named: 1)
FamilyWeights = dict[str, Annotated[float, Field(gt=0.0, le=100.0)]]


def _train_sim() -> G1SimConfig:
    # the rgd sim low level (2 ms physics, 500 Hz PD); training latency is U(20, 40) ms
    return G1SimConfig(latency_ms=(20.0, 40.0))


class CASConfig(RgdConfig):
    """Causal adaptive sampling of start frames (DESIGN.md): a failure in interval t adds
    ``gamma^(t-i) * p`` to intervals ``i in [t-s, t]``, then the weights are renormalized."""

    enabled: bool = Field(True, description="Off: start frames uniform over the clip (ablation).")
    intervals: int = Field(10, ge=1, le=1000, description="K: intervals per motion.")
    span: int = Field(3, ge=0, le=1000, description="s: earlier intervals credited per failure.")
    gamma: float = Field(0.8, gt=0.0, le=1.0, description="gamma (lambda): decay per interval.")
    p: float = Field(0.005, gt=0.0, le=1.0, description="p: mass added per failure.")


class ClipFailureConfig(RgdConfig):
    """``clip_weighting=failure`` (``train.envs.clip_sampling``): clips drawn in proportion to
    length x (floor + the clip's failure rate, an EMA over its finished episodes)."""

    ema: float = Field(0.05, gt=0.0, le=1.0, description="EMA step per finished episode [-].")
    floor: float = Field(0.1, gt=0.0, le=10.0, description="Weight of a clip never failed [-].")
    initial_rate: float = Field(0.5, ge=0.0, le=1.0, description="Starting failure rate [-].")


class TerminationConfig(RgdConfig):
    """Episode ends when the mean key-body deviation exceeds a threshold that is annealed
    (the termination curriculum) from ``start_m`` towards ``end_m``."""

    start_m: float = Field(1.5, gt=0.0, le=10.0, description="Initial threshold [m].")
    end_m: float = Field(0.3, gt=0.0, le=10.0, description="Final threshold [m].")
    schedule: Literal["linear", "adaptive", "fixed"] = Field(
        "adaptive",
        description="linear: from start to end over anneal_iters; adaptive: x decay after an "
        "iteration whose failure rate is below target_fail, / decay above 2x target; fixed.",
    )
    anneal_iters: int = Field(2000, ge=1, description="linear: iterations from start to end.")
    decay: float = Field(0.97, gt=0.0, lt=1.0, description="adaptive: factor per step.")
    target_fail: float = Field(
        0.1, gt=0.0, lt=1.0, description="adaptive: failures per episode that allow tightening."
    )
    min_height_m: float = Field(
        0.15, ge=0.0, description="Also end if the pelvis is below this height [m] (fallen)."
    )
    max_drop_m: float | None = Field(
        0.4,
        gt=0.0,
        description="Also end if the pelvis is this far below the reference's [m] (fallen: "
        "lying, the G1's pelvis is at 0.16-0.2 m, above min_height_m, and a loose deviation "
        "threshold let such episodes go on); None: off.",
    )
    max_tilt_rad: float | None = Field(
        1.0,
        gt=0.0,
        le=3.2,
        description="Also end if the pelvis's up axis is this far from the reference's [rad] "
        "(fallen over, any direction; relative, so a backflip's own rotation is not); None: off.",
    )
    max_foot_m: float | None = Field(
        None,
        gt=0.0,
        description="Also end if either foot (ankle-roll link) is this far from its reference "
        "[m]: a policy that keeps its feet planted while the reference steps is cut off at the "
        "step, not seconds later when it tips over; None: off.",
    )

    @model_validator(mode="after")
    def _check(self):
        if self.end_m > self.start_m:
            raise ValueError("termination end_m must not exceed start_m")
        return self


class AssistConfig(RgdConfig):
    """The guide (``train.envs.assist``): a spring-damper wrench on the pelvis towards the
    reference root, at a strength the curriculum takes from ``start`` to 0. Training only:
    evaluation and the student never have it."""

    enabled: bool = Field(False, description="Guide the pelvis early in training.")
    k_pos: float = Field(2000.0, ge=0.0, description="Position stiffness at strength 1 [N/m].")
    d_pos: float = Field(200.0, ge=0.0, description="Velocity damping at strength 1 [N s/m].")
    k_rot: float = Field(300.0, ge=0.0, description="Orientation stiffness [N m/rad].")
    d_rot: float = Field(30.0, ge=0.0, description="Angular damping [N m s/rad].")
    start: float = Field(1.0, ge=0.0, le=1.0, description="Initial strength [-].")
    schedule: Literal["linear", "adaptive", "fixed"] = Field(
        "adaptive",
        description="linear: to 0 over anneal_iters; adaptive: - step after an iteration "
        "whose failure rate is below target_fail, + step above 2x target; fixed.",
    )
    anneal_iters: int = Field(1000, ge=1, description="linear: iterations to 0.")
    step: float = Field(0.01, gt=0.0, le=1.0, description="adaptive: change per step [-].")
    target_fail: float = Field(
        0.2, gt=0.0, lt=1.0, description="adaptive: failures per episode that allow weakening."
    )


class DRConfig(RgdConfig):
    """Domain randomization (DESIGN.md): per episode friction and P gain, per command delay,
    periodic pushes."""

    enabled: bool = Field(True, description="Off: nominal friction, gains and mid latency.")
    friction: tuple[float, float] = Field((0.5, 2.2), description="Friction range [-].")
    kp_scale: tuple[float, float] = Field((0.75, 1.25), description="P-gain factor range [-].")
    per_joint_kp: bool = Field(True, description="Draw the P-gain factor per joint.")
    latency_ms: tuple[float, float] = Field(
        (20.0, 40.0), description="Command delay, drawn per command [ms]."
    )
    push_interval_s: float = Field(8.0, gt=0.0, description="Time between pushes [s].")
    push_vel: float = Field(
        0.5, ge=0.0, description="Push: root velocity change, x and y each U(-v, v) [m/s]."
    )


class RewardConfig(RgdConfig):
    """Reward weights (DESIGN.md's table) and kernel widths. Each step's reward is
    ``dt * sum_k weight_k * term_k`` (dt = 0.02 s); the terms are defined in
    ``train.envs.rewards``."""

    root_vel: float = Field(10.0, description="Weight: root linear velocity tracking.")
    root_vel_dir: float = Field(6.0, description="Weight: root velocity direction.")
    root_ang_vel: float = Field(1.0, description="Weight: root angular velocity tracking.")
    keypoint_pos: float = Field(10.0, description="Weight: key-body position tracking.")
    feet_pos: float = Field(12.0, description="Weight: feet position tracking.")
    pelvis_over_feet: float = Field(
        0.0,
        description="Weight: the pelvis's place between the feet, against the reference's "
        "(the weight shift of a step; 0: off).",
    )
    joint_pos: float = Field(6.0, description="Weight: joint position tracking.")
    joint_vel: float = Field(6.0, description="Weight: joint velocity tracking.")
    joint_limits: float = Field(-10.0, description="Weight: soft joint-limit violation.")
    torque_limits: float = Field(-5.0, description="Weight: torque near the effort limit.")
    termination: float = Field(-200.0, description="Weight: early termination.")
    dof_acc: float = Field(-3e-7, description="Weight: joint accelerations squared.")
    dof_error: float = Field(-0.1, description="Weight: joint offset from home squared.")
    action_rate: float = Field(-0.5, description="Weight: action change squared.")
    feet_air_time: float = Field(10.0, description="Weight: feet air time at touchdown.")
    feet_contact: float = Field(
        0.0, description="Weight: feet in (or off) contact when the reference's are (0: off)."
    )
    feet_contact_force: float = Field(-0.003, description="Weight: excess foot force.")
    stumble: float = Field(-2.0, description="Weight: feet hitting vertical surfaces.")
    waist_error: float = Field(-0.5, description="Weight: waist deviation from reference.")
    ankle_action: float = Field(-0.3, description="Weight: ankle actions squared.")
    # kernel widths and thresholds
    sigma_root_vel: float = Field(0.5, gt=0.0, description="Root velocity kernel [m/s].")
    sigma_vel_dir: float = Field(1.0, gt=0.0, description="Direction kernel [-].")
    dir_min_speed: float = Field(0.2, gt=0.0, description="Direction: speed floor [m/s].")
    sigma_ang_vel: float = Field(1.0, gt=0.0, description="Angular velocity kernel [rad/s].")
    sigma_keypoint: float = Field(0.3, gt=0.0, description="Key-body kernel [m].")
    sigma_feet: float = Field(0.2, gt=0.0, description="Feet kernel [m].")
    sigma_pelvis_feet: float = Field(0.05, gt=0.0, description="Pelvis-over-feet kernel [m].")
    sigma_joint_pos: float = Field(0.3, gt=0.0, description="Joint position kernel [rad].")
    sigma_joint_vel: float = Field(2.0, gt=0.0, description="Joint velocity kernel [rad/s].")
    soft_limit: float = Field(0.95, gt=0.0, le=1.0, description="Soft joint range [share].")
    soft_torque: float = Field(0.9, gt=0.0, le=1.0, description="Soft effort limit [share].")
    air_time_target: float = Field(0.25, ge=0.0, description="Air time offset [s].")
    air_gate_speed: float = Field(
        0.1, ge=0.0, description="Air time counts when the reference moves this fast [m/s]."
    )
    max_foot_force: float = Field(500.0, gt=0.0, description="Foot force allowance [N].")
    stumble_ratio: float = Field(5.0, gt=0.0, description="Horizontal/vertical force ratio.")
    body_frame: Literal["world", "anchor"] = Field(
        "world",
        description="Frame of the key-point and feet rewards. world: as measured; anchor: the "
        "reference bodies moved onto the robot's pelvis (its x, y and heading, the reference's "
        "height) first, so a drift already made does not zero the reward for the posture "
        "(BeyondMimic). Drift stays penalized by the root velocity terms and the termination.",
    )

    def weights(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in REWARD_TERMS}


REWARD_TERMS: tuple[str, ...] = (
    "root_vel", "root_vel_dir", "root_ang_vel", "keypoint_pos", "feet_pos", "pelvis_over_feet",
    "joint_pos", "joint_vel", "joint_limits", "torque_limits", "termination", "dof_acc",
    "dof_error", "action_rate", "feet_air_time", "feet_contact", "feet_contact_force", "stumble",
    "waist_error", "ankle_action",
)  # fmt: skip


class TrackingEnvConfig(RgdConfig):
    """The tracking environment: N G1s following reference motions at 50 Hz."""

    num_envs: int = Field(64, ge=1, le=8192, description="Environments (per torchrun rank).")
    nthread: int = Field(
        2, ge=1, le=64, description="Physics threads (shared out among torchrun ranks)."
    )
    sim: G1SimConfig = Field(default_factory=_train_sim, description="The rgd sim low level.")
    residual: bool = Field(
        True,
        description="Actions are offsets around the next reference joint positions "
        "(q_des = q_ref + 0.25 a) instead of around home (q_des = home + 0.25 a).",
    )
    action_scale: Literal["uniform", "effort"] = Field(
        "uniform",
        description="Teacher action unit: uniform = 0.25 rad on every joint (the student's "
        "unit); effort = 0.25 x effort limit / kp per joint (mjlab's), about 2x at the hips "
        "and ankles, where the low gains need the authority.",
    )
    action_clip: float = Field(10.0, gt=0.0, description="Clip actions to +-this [-].")
    proprio_history: int = Field(5, ge=1, le=10, description="Proprio steps the teacher sees.")
    max_episode_s: float = Field(20.0, gt=0.0, description="Episode cap [s].")
    hold_s: float = Field(
        0.0,
        ge=0.0,
        le=5.0,
        description="After a clip's last frame the episode goes on this long [s] with the "
        "reference held at that frame (the daemon's settle phase); 0: it ends with the clip.",
    )
    min_start_frames_left: int = Field(
        10, ge=1, description="Start at least this many frames before a clip's end."
    )
    start_pose: Literal["reference", "stand"] = Field(
        "reference",
        description="Reset state: the reference's (reference-state initialization), or "
        "standing still at home where the clip starts, facing its heading, as a motion "
        "starts under rgd serve.",
    )
    stand_start_prob: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Share of resets (when start_pose=reference) that start at the clip's "
        "first frame standing still at home, as under rgd serve, instead of a CAS-drawn "
        "reference state [-].",
    )
    clip_weighting: Literal["duration", "uniform", "failure"] = Field(
        "duration",
        description="How clips are drawn at reset: in proportion to length, uniformly, or "
        "failure: length x (floor + the clip's failure rate), more samples where it fails.",
    )
    clip_failure: ClipFailureConfig = Field(
        default_factory=ClipFailureConfig, description="clip_weighting=failure's settings."
    )
    clip_family_weights: FamilyWeights = Field(
        default_factory=dict,
        description="Weight per motion family multiplying clip_weighting's draw weight (a "
        'family not named: 1), e.g. {"walk_forward": 4}; each named family must have '
        "training clips [-].",
    )
    cas: CASConfig = Field(default_factory=CASConfig, description="Causal adaptive sampling.")
    termination: TerminationConfig = Field(
        default_factory=TerminationConfig, description="Termination curriculum."
    )
    dr: DRConfig = Field(default_factory=DRConfig, description="Domain randomization.")
    assist: AssistConfig = Field(
        default_factory=AssistConfig, description="Guide curriculum (training only)."
    )
    rewards: RewardConfig = Field(default_factory=RewardConfig, description="Reward table.")
    seed: int = Field(0, ge=0, description="Seed of resets, randomization and latency.")


def on_physics(cfg: TrackingEnvConfig, physics: Literal["run", "sim"]) -> TrackingEnvConfig:
    """``cfg`` as it is (``run``) or on rgd sim's physics (``sim``: its timestep and PD rate),
    so a teacher trained on coarser physics is judged on the robot the daemon drives, all else
    (latency, gains) its own."""
    if physics == "run":
        return cfg
    base = G1SimConfig()
    sim = cfg.sim.model_copy(
        update={"physics_dt": base.physics_dt, "lowlevel_hz": base.lowlevel_hz}
    )
    return cfg.model_copy(update={"sim": sim})
