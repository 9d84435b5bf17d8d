"""The robot as the controller sees it: low-level command and state, their validation, and the
``Robot`` interface that both the LCM link and the in-process ``G1Sim`` implement.

Arrays are numpy float64 in ``sim.g1_facts.JOINT_ORDER``. The command check here is the single
definition of "a command the robot may apply"; the sim enforces it on receipt and the daemon
checks its own output against it before publishing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Protocol, runtime_checkable

import numpy as np

from sim.g1_facts import G1, NUM_JOINTS, NUM_KEY_BODIES, G1Facts


class CmdMode(IntEnum):
    NORMAL = 0
    DAMPING = 1


class MotorMode(IntEnum):
    NORMAL = 0
    DAMPING = 1
    HOLD = 2


class Reject(IntEnum):
    """Why a command was refused (values match ``lowstate_t.REJECT_*``)."""

    NONE = 0
    NONFINITE = 1
    GAINS = 2
    Q_RANGE = 3
    DQ_RANGE = 4
    TAU_RANGE = 5
    STALE_SEQ = 6
    OTHER_SOURCE = 7
    BAD_MODE = 8
    UNDECODABLE = 9

    @property
    def text(self) -> str:
        return _REJECT_TEXT[self]


_REJECT_TEXT = {
    Reject.NONE: "ok",
    Reject.NONFINITE: "NaN or inf in command",
    Reject.GAINS: "kp/kd negative or beyond the sane bound",
    Reject.Q_RANGE: "q outside the joint range",
    Reject.DQ_RANGE: "dq beyond the joint velocity limit",
    Reject.TAU_RANGE: "tau_ff beyond the effort limit",
    Reject.STALE_SEQ: "stale or duplicate seq",
    Reject.OTHER_SOURCE: "a second controller is already driving the robot",
    Reject.BAD_MODE: "unknown mode",
    Reject.UNDECODABLE: "bytes did not decode as lowcmd_t",
}


def _zeros() -> np.ndarray:
    return np.zeros(NUM_JOINTS)


@dataclass
class LowCmd:
    """One joint-level command (``lowcmd_t``)."""

    q: np.ndarray = field(default_factory=_zeros)
    dq: np.ndarray = field(default_factory=_zeros)
    kp: np.ndarray = field(default_factory=_zeros)
    kd: np.ndarray = field(default_factory=_zeros)
    tau_ff: np.ndarray = field(default_factory=_zeros)
    mode: int = CmdMode.NORMAL
    seq: int = 0
    state_seq: int = -1
    source_id: int = 0
    utime: int = 0

    @classmethod
    def position(cls, q: np.ndarray, facts: G1Facts = G1, stand: bool = False, **kw) -> LowCmd:
        """Track joint positions ``q`` with the facts' (policy) gains, or with the stiffer
        stand gains that hold a pose without a balance policy."""
        return cls(
            q=np.asarray(q, dtype=np.float64).copy(),
            kp=(facts.stand_kp if stand else facts.kp).copy(),
            kd=(facts.stand_kd if stand else facts.kd).copy(),
            **kw,
        )

    @classmethod
    def damping(cls, facts: G1Facts = G1, **kw) -> LowCmd:
        """The safe stop: kp = 0, kd from the facts, nothing else."""
        return cls(kd=facts.kd.copy(), mode=CmdMode.DAMPING, **kw)


@dataclass
class LowState:
    """One robot state sample (``lowstate_t``)."""

    q: np.ndarray = field(default_factory=_zeros)
    dq: np.ndarray = field(default_factory=_zeros)
    tau_est: np.ndarray = field(default_factory=_zeros)
    imu_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    imu_gyro: np.ndarray = field(default_factory=lambda: np.zeros(3))
    imu_accel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    foot_force: np.ndarray = field(default_factory=lambda: np.zeros(2))
    motor_mode: int = MotorMode.HOLD
    seq: int = 0
    tick: int = 0
    utime: int = 0
    cmd_received: int = 0
    cmd_rejected: int = 0
    cmd_dropped: int = 0
    cmd_undecodable: int = 0
    last_reject: int = Reject.NONE
    cmd_applied_seq: int = -1
    cmd_applied_utime: int = 0
    # not on the wire: when the receiver got this sample, on the receiver's clock (s)
    rx_time: float = float("nan")


@dataclass
class SimTruth:
    """Privileged simulator state (``sim_truth_t``), for evaluation and training only."""

    root_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    root_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    root_lin_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    root_ang_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    keybody_pos: np.ndarray = field(default_factory=lambda: np.zeros((NUM_KEY_BODIES, 3)))
    foot_contact: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))
    sim_time: float = 0.0
    seq: int = 0
    tick: int = 0
    utime: int = 0


@dataclass(frozen=True)
class CommandLimits:
    """What the low level accepts. Gains above ``gain_bound_scale`` x the facts' defaults are
    treated as a bug upstream, not a tuning choice."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray
    kp_max: np.ndarray
    kd_max: np.ndarray
    q_tolerance: float = 1e-6

    @classmethod
    def from_facts(cls, facts: G1Facts = G1, gain_bound_scale: float = 12.0) -> CommandLimits:
        return cls(
            q_lower=facts.q_lower,
            q_upper=facts.q_upper,
            dq_max=facts.velocity_limit,
            tau_max=facts.effort_limit,
            kp_max=facts.kp * gain_bound_scale,
            kd_max=facts.kd * gain_bound_scale,
        )


def check_command(cmd: LowCmd, limits: CommandLimits) -> Reject:
    """The first reason ``cmd`` must not be applied, or ``Reject.NONE``.

    Sequence and source checks need link state and live in the receiver; this is the
    content check.
    """
    if cmd.mode not in (CmdMode.NORMAL, CmdMode.DAMPING):
        return Reject.BAD_MODE
    arrays = (cmd.q, cmd.dq, cmd.kp, cmd.kd, cmd.tau_ff)
    if any(a.shape != (NUM_JOINTS,) for a in arrays):
        return Reject.NONFINITE
    if not all(np.isfinite(a).all() for a in arrays):
        return Reject.NONFINITE
    if (cmd.kd < 0).any() or (cmd.kd > limits.kd_max).any():
        return Reject.GAINS
    if cmd.mode == CmdMode.DAMPING:
        return Reject.NONE
    if (cmd.kp < 0).any() or (cmd.kp > limits.kp_max).any():
        return Reject.GAINS
    tol = limits.q_tolerance
    if (cmd.q < limits.q_lower - tol).any() or (cmd.q > limits.q_upper + tol).any():
        return Reject.Q_RANGE
    if (np.abs(cmd.dq) > limits.dq_max).any():
        return Reject.DQ_RANGE
    if (np.abs(cmd.tau_ff) > limits.tau_max).any():
        return Reject.TAU_RANGE
    return Reject.NONE


@runtime_checkable
class Robot(Protocol):
    """What a controller needs from a robot, in-process (``G1Sim``) or over LCM."""

    def read_state(self) -> LowState | None:
        """The freshest state sample, or None before the first one."""
        ...

    def send(self, cmd: LowCmd) -> None:
        """Hand a command to the robot (it may delay, drop or refuse it)."""
        ...
