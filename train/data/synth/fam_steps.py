"""Stepping families: walk forward / backward / in a circle, run, march, sidestep, turn in place."""

from __future__ import annotations

import numpy as np

from train.data.synth.family import Family, lerp, side_of, speed_words
from train.data.synth.locomotion import Gait, locomote


def _walk_cycle(speed: float) -> float:
    stride = min(0.55 + 0.55 * speed, 1.5)
    return stride / max(speed, 0.2)


def _speed_u(p) -> float:
    return p.get("speed_u", 0.5)


# --------------------------------------------------------------------------- walk forward


def _walk_sample(rng, u):
    speed = lerp(0.5, 1.7, u)
    return {
        "speed": speed,
        "speed_u": u,
        "duration": lerp(3.5, 9.0, rng.random()),
        "lead": side_of(rng),
        "swing": lerp(0.2, 0.45, rng.random()),
        "rest": lerp(0.3, 0.8, rng.random()),
    }


def _walk_make(p):
    g = Gait(
        duration=p["duration"],
        speed=p["speed"],
        cycle=_walk_cycle(p["speed"]),
        lead=p["lead"],
        arm_swing=p["swing"],
        rest=p["rest"],
        lean=0.02 + 0.03 * p["speed"],
    )
    return [locomote(g)]


def _walk_phrases(p):
    s = speed_words(_speed_u(p))
    out = [f"walk forward {w}".strip() for w in s] + [
        "walk straight ahead",
        "take a few steps forward",
        "walk forward in a straight line",
    ]
    if _speed_u(p) < 0.3:
        out += ["stroll forward", "walk forward leisurely"]
    if _speed_u(p) > 0.7:
        out += ["walk briskly forward", "walk forward with long strides"]
    return out


# --------------------------------------------------------------------------- walk backward


def _back_sample(rng, u):
    return {
        "speed": lerp(0.35, 0.9, u),
        "speed_u": u,
        "duration": lerp(3.0, 8.0, rng.random()),
        "lead": side_of(rng),
        "rest": lerp(0.3, 0.8, rng.random()),
    }


def _back_make(p):
    g = Gait(
        duration=p["duration"],
        speed=p["speed"],
        direction=np.pi,
        cycle=_walk_cycle(p["speed"]) * 1.1,
        lead=p["lead"],
        arm_swing=0.2,
        rest=p["rest"],
        lean=-0.02,
        swing_height=0.06,
    )
    return [locomote(g)]


def _back_phrases(p):
    s = speed_words(_speed_u(p))
    return [f"walk backward {w}".strip() for w in s] + [
        "walk backwards",
        "step backwards",
        "back up a few steps",
        "move backward on foot",
        "walk in reverse",
    ]


# --------------------------------------------------------------------------- walk in a circle


def _circle_sample(rng, u):
    radius = lerp(0.8, 1.8, u)
    speed = lerp(0.6, 1.1, rng.random())
    frac = lerp(0.75, 1.0, rng.random())
    dur = min(2 * np.pi * radius * frac / speed + 1.6, 10.0)
    frac = (dur - 1.6) * speed / (2 * np.pi * radius)
    return {
        "radius": radius,
        "speed": speed,
        "duration": dur,
        "turns": frac,
        "side": side_of(rng),
        "lead": side_of(rng),
    }


def _circle_make(p):
    sign = 1.0 if p["side"] == "left" else -1.0
    g = Gait(
        duration=p["duration"],
        speed=p["speed"],
        turn=sign * 2 * np.pi * p["turns"],
        cycle=_walk_cycle(p["speed"]),
        lead=p["lead"],
        rest=0.4,
        accel=0.6,
    )
    return [locomote(g)]


def _circle_phrases(p):
    side = p["side"]
    rot = "counterclockwise" if side == "left" else "clockwise"
    return [
        f"walk in a circle to the {side}",
        f"walk around in a {rot} circle",
        f"walk in a circle {rot}",
        f"walk in a circle, turning {side}",
        "walk around in a circle",
        f"circle around to the {side} while walking",
    ]


# --------------------------------------------------------------------------- run


def _run_sample(rng, u):
    return {
        "speed": lerp(2.0, 4.0, u),
        "speed_u": u,
        "duration": lerp(3.0, 7.0, rng.random()),
        "lead": side_of(rng),
    }


def _run_make(p):
    v = p["speed"]
    g = Gait(
        duration=p["duration"],
        speed=v,
        cycle=0.78 - 0.035 * (v - 2),
        duty=0.36 - 0.03 * (v - 2),
        swing_height=0.12 + 0.05 * (v - 2),
        lead=p["lead"],
        rest=0.4,
        accel=1.0,
        lean=0.08 + 0.04 * v,
        arm_swing=0.45 + 0.05 * v,
        arm_reach=0.62,
        arm_raise=0.55,
        crouch=0.02,
    )
    return [locomote(g)]


def _run_phrases(p):
    u = _speed_u(p)
    out = ["run forward", "run straight ahead", "run forward in a straight line"]
    out += ["jog forward", "jog ahead at an easy pace"] if u < 0.35 else []
    out += ["sprint forward", "run forward very fast", "dash ahead"] if u > 0.7 else []
    return out


# --------------------------------------------------------------------------- march


def _march_sample(rng, u):
    return {
        "knee": lerp(0.18, 0.38, u),
        "duration": lerp(3.0, 8.0, rng.random()),
        "forward": bool(rng.random() < 0.4),
        "lead": side_of(rng),
        "cycle": lerp(0.9, 1.3, rng.random()),
    }


def _march_make(p):
    g = Gait(
        duration=p["duration"],
        speed=0.45 if p["forward"] else 0.0,
        cycle=p["cycle"],
        duty=0.62,
        swing_height=p["knee"],
        lead=p["lead"],
        rest=0.4,
        arm_swing=0.65,
        arm_reach=0.78,
        bob=0.0,
    )
    return [locomote(g)]


def _march_phrases(p):
    high = " with high knees" if p["knee"] > 0.28 else ""
    if p["forward"]:
        return [
            f"march forward{high}",
            "march ahead like a soldier",
            f"march forward, lifting {{their}} knees{high and ' high'}",
            "walk forward in a march",
        ]
    return [
        f"march in place{high}",
        "march on the spot",
        f"march in place, lifting {{their}} knees{high and ' high'}",
        "stomp in place like a marching soldier",
    ]


# --------------------------------------------------------------------------- sidestep


def _side_sample(rng, u):
    step = lerp(0.1, 0.2, u)
    cycle = lerp(0.9, 1.3, rng.random())
    return {
        "step": step,
        "cycle": cycle,
        "duration": lerp(3.0, 7.0, rng.random()),
        "side": side_of(rng),
        "width": lerp(0.26, 0.34, rng.random()),
    }


def _side_make(p):
    sign = 1.0 if p["side"] == "left" else -1.0
    g = Gait(
        duration=p["duration"],
        speed=p["step"] / (p["cycle"] / 2),
        direction=sign * np.pi / 2,
        cycle=p["cycle"],
        width=p["width"],
        lead=p["side"],
        rest=0.4,
        arm_swing=0.05,
        swing_height=0.06,
        bob=0.01,
    )
    return [locomote(g)]


def _side_phrases(p):
    s = p["side"]
    return [
        f"sidestep to the {s}",
        f"step sideways to the {s}",
        f"shuffle to the {s}",
        f"move to the {s} with side steps",
        f"take a few steps to the {s}",
        f"side step {s}",
    ]


# --------------------------------------------------------------------------- turn in place


def _turn_sample(rng, u):
    angle = lerp(np.pi / 2, np.pi, u)
    return {
        "angle": angle,
        "side": side_of(rng),
        "duration": lerp(2.5, 5.0, rng.random()),
        "lead": side_of(rng),
    }


def _turn_make(p):
    sign = 1.0 if p["side"] == "left" else -1.0
    g = Gait(
        duration=p["duration"],
        speed=0.0,
        turn=sign * p["angle"],
        cycle=1.0,
        lead=p["side"],
        rest=0.4,
        arm_swing=0.05,
        swing_height=0.05,
        bob=0.0,
        accel=0.6,
    )
    return [locomote(g)]


def _turn_phrases(p):
    s = p["side"]
    rot = "counterclockwise" if s == "left" else "clockwise"
    if p["angle"] > 2.6:
        return [
            f"turn around to the {s}",
            "turn around in place",
            f"turn around {rot}",
            f"turn to face the other way, turning {s}",
            f"do an about-face to the {s}",
        ]
    return [
        f"turn to the {s}",
        f"turn {s} in place",
        f"turn {rot} on the spot",
        f"rotate {their_body()} to the {s}",
        f"step around to face {s}",
    ]


def their_body() -> str:
    return "{their} body"


FAMILIES = [
    Family("walk_forward", _walk_sample, _walk_make, _walk_phrases, "speed"),
    Family("walk_backward", _back_sample, _back_make, _back_phrases, "speed"),
    Family("walk_circle", _circle_sample, _circle_make, _circle_phrases, "radius"),
    Family("run", _run_sample, _run_make, _run_phrases, "speed"),
    Family("march", _march_sample, _march_make, _march_phrases, "knee"),
    Family("sidestep", _side_sample, _side_make, _side_phrases, "step"),
    Family("turn_in_place", _turn_sample, _turn_make, _turn_phrases, "angle"),
]
