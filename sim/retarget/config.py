"""Retargeting settings (a frozen config whose descriptions are CLI help)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rgd.config import RgdConfig


class RetargetConfig(RgdConfig):
    """Human (HumanML3D 22 joints) -> G1 key-point retargeting."""

    contact_speed: float = Field(
        0.35, gt=0.0, le=3.0, description="A human foot is planted below this speed [m/s]."
    )
    contact_height: float = Field(
        0.05,
        gt=0.0,
        le=0.3,
        description="... and with its ankle less than this above its standing height [m].",
    )
    min_contact_frames: int = Field(
        3, ge=1, le=50, description="Contact runs shorter than this are swing [frames @ 50 Hz]."
    )
    balance: Literal["none", "lipm"] = Field(
        "none",
        description="Balance of steps: none (the scaled human pelvis path), or lipm (the "
        "pelvis moved onto the linear inverted pendulum whose zero-moment point follows the "
        "stance foot, so the G1 shifts its weight before a foot lifts; see "
        "sim.retarget.balance).",
    )
    balance_max_shift_m: float = Field(
        0.25,
        gt=0.0,
        le=0.5,
        description="lipm: the pelvis moves at most this far [m]. The scaling loses ~0.1 m of "
        "sway and a pendulum's start or stop leads the pelvis by up to ~0.2 m; more means a "
        "single support that is no step (a wide stance with one foot's contact missed), and "
        "is cut to this.",
    )
    ik_iters_first: int = Field(
        40, ge=1, le=500, description="fast: IK iterations on the first frame (cold start)."
    )
    ik_iters: int = Field(
        2, ge=1, le=50, description="fast: IK iterations per later frame (warm-started)."
    )
    ik_iters_extra: int = Field(
        8,
        ge=0,
        le=100,
        description="fast: further iterations (at most) on frames still off by more than "
        "ik_tol, e.g. in fast rotations.",
    )
    ik_tol: float = Field(
        0.05, gt=0.0, le=1.0, description="fast: key-point error that needs more iterations [m]."
    )
    ik_damping: float = Field(
        1e-3, ge=0.0, le=10.0, description="fast: Levenberg-Marquardt damping of each IK step."
    )
    w_pelvis: float = Field(2.0, ge=0.0, description="Pelvis position weight [1/m].")
    w_pelvis_rot: float = Field(1.0, ge=0.0, description="Pelvis and torso orientation [1/rad].")
    w_foot: float = Field(3.0, ge=0.0, description="Ankle position weight in swing [1/m].")
    w_foot_contact: float = Field(
        10.0, ge=0.0, description="Ankle position weight while planted [1/m]."
    )
    w_foot_rot: float = Field(
        0.2,
        ge=0.0,
        description="Foot orientation weight in swing [1/rad] (low: human ankles bend further "
        "than the G1's, e.g. pointed toes in a flip).",
    )
    w_foot_rot_contact: float = Field(
        1.0, ge=0.0, description="Foot orientation weight while planted (flat) [1/rad]."
    )
    w_knee: float = Field(0.5, ge=0.0, description="Knee position weight [1/m].")
    w_shoulder: float = Field(0.5, ge=0.0, description="Shoulder position weight [1/m].")
    w_elbow: float = Field(0.8, ge=0.0, description="Elbow position weight [1/m].")
    w_hand: float = Field(1.5, ge=0.0, description="Wrist position weight [1/m].")
    w_posture: float = Field(
        0.05, ge=0.0, description="Pull towards the home posture (regularization) [1/rad]."
    )
    w_posture_aux: float = Field(
        0.3,
        ge=0.0,
        description="Posture weight of hip roll/yaw, ankle roll, waist and wrists [1/rad].",
    )
    w_smooth: float = Field(
        0.2, ge=0.0, description="fast: damping of the per-frame joint change [1/rad]."
    )
    reseed_error: float = Field(
        0.06,
        ge=0.0,
        le=1.0,
        description="fast: a limb further than this from its targets is re-solved from its "
        "home posture (escapes IK branches trapped at joint limits; 0: off) [m].",
    )
    reseed_iters: int = Field(
        12, ge=1, le=200, description="fast: IK iterations after re-seeding a limb."
    )
    limit_margin: float = Field(
        0.01, ge=0.0, le=0.2, description="Stay this far inside every joint limit [rad]."
    )
    smooth_sigma: float = Field(
        0.8, ge=0.0, le=10.0, description="Gaussian smoothing of the solved motion [frames]."
    )
    phc_iters: int = Field(
        1000, ge=1, le=20000, description="phc: optimization iterations per clip."
    )
    phc_lr: float = Field(0.02, gt=0.0, le=1.0, description="phc: Adam learning rate.")
    phc_w_smooth: float = Field(
        0.5, ge=0.0, description="phc: weight of joint and root acceleration [per (m or rad)^2]."
    )
    phc_w_contact: float = Field(
        10.0, ge=0.0, description="phc: weight of planted-foot velocity [per (m/frame)^2]."
    )
    phc_w_ground: float = Field(
        50.0, ge=0.0, description="phc: weight of sole points below the ground [per m^2]."
    )
    phc_init: Literal["home", "fast"] = Field(
        "fast",
        description="phc: start from the fast IK solution, or from the home pose placed at "
        "the scaled pelvis (PHC's own start; slower to converge, can stay in local minima).",
    )
    ground_clearance: float = Field(
        0.0, ge=0.0, le=0.05, description="Lowest robot point is kept at least this high [m]."
    )
    robot_contact_height: float = Field(
        0.03, gt=0.0, le=0.2, description="A planted G1 foot's sole is below this height [m]."
    )
    min_frames: int = Field(
        10, ge=2, le=1000, description="Clips shorter than this are rejected [source frames]."
    )
