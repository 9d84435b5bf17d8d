"""The Unitree G1 23-DoF facts: the one place that owns the joint order and robot constants.

Everything else (LCM types, the MuJoCo model, observations, artifacts, the daemon) imports
joint order, limits, gains and the home pose from here. The numbers come from the packaged
``assets/g1_23dof.json`` (a copy of the project's shared facts file), so an installed rgd needs
nothing outside its own package. This module deliberately does not import MuJoCo.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

FACTS_FILE = "g1_23dof.json"

# The facts' gains (10 Hz natural frequency) are the ones policies are trained with; they are
# too soft to hold the home pose without a balance policy: the whole-body CoM sits ~4.5 cm in
# front of the ankles and two ankles at kp 28.5 give 2*kp << m*g*h (~224 N*m/rad), so the robot
# leans onto its toes and tips (measured: falls at 1x-6x, holds at 8x with 0.07 rad tilt, at
# 10x with 0.045 rad). Holding a pose with PD alone (the sim's stand, the daemon's stand-up
# ramp) therefore uses these stiffer gains, like a real robot's stand-up routine.
STAND_GAIN_SCALE = 10.0


@dataclass(frozen=True)
class JointFacts:
    """One actuated hinge joint, as the low-level controller sees it."""

    name: str
    body: str
    axis: tuple[float, float, float]
    range: tuple[float, float]
    effort_limit: float
    velocity_limit: float
    armature: float
    damping: float
    frictionloss: float
    actuator: str
    kp: float
    kd: float
    home: float


@dataclass(frozen=True)
class G1Facts:
    """The whole robot: joints in Unitree order, the body tree, key bodies and the home pose."""

    joints: tuple[JointFacts, ...]
    bodies: tuple[dict[str, Any], ...] = field(repr=False)
    keybodies: tuple[str, ...]
    root_height_home: float
    total_mass: float
    source: str = ""

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    def _column(self, attr: str) -> np.ndarray:
        arr = np.array([getattr(j, attr) for j in self.joints], dtype=np.float64)
        arr.setflags(write=False)
        return arr

    @cached_property
    def home_q(self) -> np.ndarray:
        return self._column("home")

    @cached_property
    def kp(self) -> np.ndarray:
        return self._column("kp")

    @cached_property
    def kd(self) -> np.ndarray:
        return self._column("kd")

    @cached_property
    def stand_kp(self) -> np.ndarray:
        return self._column("kp") * STAND_GAIN_SCALE

    @cached_property
    def stand_kd(self) -> np.ndarray:
        return self._column("kd") * STAND_GAIN_SCALE

    @cached_property
    def effort_limit(self) -> np.ndarray:
        return self._column("effort_limit")

    @cached_property
    def velocity_limit(self) -> np.ndarray:
        return self._column("velocity_limit")

    @cached_property
    def q_lower(self) -> np.ndarray:
        arr = np.array([j.range[0] for j in self.joints], dtype=np.float64)
        arr.setflags(write=False)
        return arr

    @cached_property
    def q_upper(self) -> np.ndarray:
        arr = np.array([j.range[1] for j in self.joints], dtype=np.float64)
        arr.setflags(write=False)
        return arr

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"unknown G1 joint {name!r}") from None

    def summary(self) -> dict[str, Any]:
        """Facts that an artifact manifest records and the daemon checks at load."""
        return {
            "robot": "unitree_g1_23dof",
            "num_joints": self.num_joints,
            "joint_order": list(self.joint_names),
            "home_q": [round(float(x), 6) for x in self.home_q],
            "keybodies": list(self.keybodies),
        }


def _joint_from_dict(d: dict[str, Any]) -> JointFacts:
    return JointFacts(
        name=d["name"],
        body=d["body"],
        axis=tuple(float(x) for x in d["axis"]),
        range=(float(d["range"][0]), float(d["range"][1])),
        effort_limit=float(d["effort_limit"]),
        velocity_limit=float(d["velocity_limit"]),
        armature=float(d["armature"]),
        damping=float(d["damping"]),
        frictionloss=float(d["frictionloss"]),
        actuator=str(d["actuator"]),
        kp=float(d["kp"]),
        kd=float(d["kd"]),
        home=float(d["home"]),
    )


def facts_from_dict(raw: dict[str, Any]) -> G1Facts:
    """Build facts from the JSON layout; joints are re-ordered into ``joint_order``."""
    by_name = {j["name"]: j for j in raw["joints"]}
    missing = [n for n in raw["joint_order"] if n not in by_name]
    if missing:
        raise ValueError(f"joint_order names joints with no entry: {missing}")
    return G1Facts(
        joints=tuple(_joint_from_dict(by_name[n]) for n in raw["joint_order"]),
        bodies=tuple(raw["bodies"]),
        keybodies=tuple(raw["keybodies_suggested"]),
        root_height_home=float(raw["root_height_home"]),
        total_mass=float(raw["total_mass"]),
        source=str(raw.get("source", "")),
    )


def packaged_facts_path() -> Path:
    return Path(str(resources.files("sim") / "assets" / FACTS_FILE))


@lru_cache(maxsize=4)
def load_facts(path: str | None = None) -> G1Facts:
    """Load the G1 facts (the packaged copy unless ``path`` is given)."""
    p = Path(path) if path else packaged_facts_path()
    return facts_from_dict(json.loads(p.read_text()))


G1 = load_facts()
JOINT_ORDER: tuple[str, ...] = G1.joint_names
NUM_JOINTS: int = G1.num_joints
KEY_BODIES: tuple[str, ...] = G1.keybodies
NUM_KEY_BODIES: int = len(KEY_BODIES)
FOOT_BODIES: tuple[str, str] = ("left_ankle_roll_link", "right_ankle_roll_link")
ROOT_BODY = "pelvis"
IMU_SITE = "imu_in_pelvis"
