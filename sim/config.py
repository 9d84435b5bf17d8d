"""Configuration of the simulated G1 low level and of the ``rgd sim`` process."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, BeforeValidator, Field, model_validator

from rgd.config import RgdConfig
from rgd.protocol import DEFAULT_LCM_URL


def parse_latency_ms(text: str) -> tuple[float, float]:
    """``"18:30"`` -> (18, 30); ``"25"`` -> (25, 25) (fixed); ``"0"`` -> no latency."""
    parts = text.split(":")
    if len(parts) not in (1, 2):
        raise ValueError(f"latency {text!r}: expected MS or MIN:MAX")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"latency {text!r}: not a number") from None
    lo, hi = (vals[0], vals[0]) if len(vals) == 1 else (vals[0], vals[1])
    return lo, hi


def format_latency_ms(window: tuple[float, float]) -> str:
    """(18, 30) -> ``"18:30"``: ``parse_latency_ms``'s inverse, for messages and titles."""
    return ":".join(f"{v:g}" for v in window)


def check_latency_ms(window: tuple[float, float]) -> tuple[float, float]:
    """``window`` if it is a latency window the low level can emulate, else ValueError."""
    lo, hi = window
    if lo < 0 or hi < lo or hi > 1000:
        raise ValueError(f"latency_ms {window}: need 0 <= MIN <= MAX <= 1000")
    return window


def _latency_in(v):
    if isinstance(v, (int, float)):  # one number, as ``--set x=25`` gives it: fixed
        return (v, v)
    return parse_latency_ms(v) if isinstance(v, str) else v


# A command latency window [ms]: (MIN, MAX) or the CLI's "MIN:MAX" / "MS", checked.
LatencyWindow = Annotated[
    tuple[float, float], BeforeValidator(_latency_in), AfterValidator(check_latency_ms)
]


class G1SimConfig(RgdConfig):
    """The emulated G1 low-level controller: physics, PD, latency, loss and motor timeout."""

    physics_dt: float = Field(0.002, gt=0.0, le=0.01, description="Physics timestep [s].")
    lowlevel_hz: float = Field(
        500.0, ge=50.0, le=4000.0, description="Low-level tick and state rate [Hz]."
    )
    latency_ms: LatencyWindow = Field(
        (18.0, 30.0),
        description="Command latency window [ms], MIN:MAX; each command is applied after a "
        "delay drawn uniformly from it (MIN = MAX: fixed; 0: none).",
    )
    drop_prob: float = Field(
        0.0, ge=0.0, le=1.0, description="Probability that a command is lost [0-1]."
    )
    motor_timeout_s: float = Field(
        0.1,
        gt=0.0,
        le=10.0,
        description="Motors fall back to damping when no valid command arrived for this long [s].",
    )
    start: Literal["stand", "damped"] = Field(
        "stand",
        description="Before the first command: hold the home pose with the sim's own PD "
        "(as on a stand), or start damped.",
    )
    seed: int = Field(0, ge=0, description="Seed for latency draws, loss and randomization.")
    gain_bound_scale: float = Field(
        12.0,
        ge=1.0,
        le=50.0,
        description="Commands with kp or kd above this multiple of the facts' gains are "
        "rejected (the stand gains are 10x).",
    )
    contact_force_threshold: float = Field(
        5.0, ge=0.0, description="Foot counts as in contact above this force [N]."
    )
    floor_friction: float = Field(1.0, gt=0.0, le=5.0, description="Floor friction coefficient.")
    gantry: bool = Field(
        False,
        description="Hang the pelvis from a virtual gantry (spring-damper to the home pose), "
        "as when testing an untrained controller on a real robot.",
    )
    robot_xml: str | None = Field(
        None, description="Use this G1 MJCF instead of the built model (joints mapped by name)."
    )

    @model_validator(mode="after")
    def _check(self):
        sub = 1.0 / (self.lowlevel_hz * self.physics_dt)
        if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
            raise ValueError(
                f"1/(lowlevel_hz*physics_dt) = {sub:.4f} must be a whole number of substeps"
            )
        return self

    @property
    def substeps(self) -> int:
        return round(1.0 / (self.lowlevel_hz * self.physics_dt))

    @property
    def tick_dt(self) -> float:
        return 1.0 / self.lowlevel_hz


class SimRunConfig(RgdConfig):
    """The ``rgd sim`` process: the G1 low level served over LCM."""

    sim: G1SimConfig = Field(default_factory=G1SimConfig, description="Low-level emulation.")
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (UDP multicast).")
    paced: bool = Field(
        True, description="Real-time pacing on absolute deadlines (off: run as fast as possible)."
    )
    duration_s: float | None = Field(
        None, gt=0.0, description="Stop after this much simulated time [s] (default: run on)."
    )
    truth_hz: float = Field(
        50.0, ge=0.0, le=500.0, description="Rate of privileged sim_truth_t messages [Hz]."
    )
    viewer: bool = Field(False, description="Open MuJoCo's passive viewer (needs a display).")
    status_line: bool = Field(True, description="Print a one-line live status.")
    rt_priority: int | None = Field(
        None,
        ge=1,
        le=99,
        description="SCHED_FIFO priority for the 500 Hz loop where permitted (the real low "
        "level runs on its own real-time core).",
    )
