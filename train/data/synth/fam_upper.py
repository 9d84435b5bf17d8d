"""Arm, head and trunk gestures with both feet planted: waves, raising and reaching, claps,
punches, salutes, arm circles, looking around, stretching."""

from __future__ import annotations

import numpy as np

from train.data.synth.body import ARM, SHOULDER_IN_CHEST, SIDES
from train.data.synth.captions import times_word
from train.data.synth.family import Family, adv, lerp, side_of
from train.data.synth.motion import arm_target, base, blend_arm, ramp, window

RAISE = 0.55  # s to bring an arm up (and down)


def _sides(side: str) -> list[str]:
    return ["left", "right"] if side == "both" else [side]


def _chest_point(side: str, point) -> np.ndarray:
    """A point in the chest frame (relative to spine3) as a wrist target for that arm."""
    return np.asarray(point, dtype=float) - SHOULDER_IN_CHEST[side]


# --------------------------------------------------------------------------- wave


def _wave_sample(side):
    def sample(rng, u):
        return {
            "side": side,
            "amp": lerp(0.25, 0.6, u),
            "freq": lerp(1.4, 2.8, rng.random()),
            "reps": int(rng.integers(2, 7)),
            "high": bool(rng.random() < 0.6),
            "rest": lerp(0.3, 0.8, rng.random()),
        }

    return sample


def _wave_make(p):
    dur = p["reps"] / p["freq"]
    total = 2 * p["rest"] + 2 * RAISE + dur
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], RAISE)
    on = ramp(t, p["rest"] + RAISE * 0.6, p["rest"] + RAISE) * (
        1 - ramp(t, total - p["rest"] - RAISE, total - p["rest"] - RAISE * 0.6)
    )
    for side in _sides(p["side"]):
        osc = p["amp"] * np.sin(2 * np.pi * p["freq"] * (t - p["rest"] - RAISE)) * on
        tgt = arm_target(side, 2.5 if p["high"] else 2.05, 1.1 + osc, 0.7)
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 1.0, -0.7, -0.1], tgt.shape), w)
    if p["side"] != "both":
        seg.spine[:, 1] += -SIDES[p["side"]] * 0.05 * w
        seg.neck[:, 0] += SIDES[p["side"]] * 0.15 * w
    return [seg]


def _wave_phrases(p):
    s = p["side"]
    n = times_word(p["reps"]) if p["reps"] <= 3 else ""
    if s == "both":
        return [
            "wave with both hands",
            "wave both arms above {their} head",
            "raise both hands and wave",
            adv("wave both hands", n),
            "wave hello with both hands",
            "wave excitedly with both arms",
        ]
    return [
        f"wave {{their}} {s} hand",
        f"wave with {{their}} {s} hand",
        f"wave hello with the {s} hand",
        f"raise {{their}} {s} hand and wave",
        adv(f"wave the {s} arm", n),
        f"give a wave with {{their}} {s} hand",
        f"greet someone by waving the {s} hand",
    ]


# --------------------------------------------------------------------------- raise arms


def _raise_sample(both):
    def sample(rng, u):
        return {
            "side": "both" if both else side_of(rng),
            "elev": lerp(1.5, 3.0, u),
            "plane": "front" if rng.random() < 0.5 else "side",
            "hold": lerp(0.5, 2.5, rng.random()),
            "rest": lerp(0.3, 0.8, rng.random()),
            "reps": int(rng.integers(1, 3)),
        }

    return sample


def _raise_make(p):
    cycle = 2 * RAISE + p["hold"]
    total = 2 * p["rest"] + p["reps"] * cycle
    seg, t = base(total)
    w = sum(
        window(t, p["rest"] + k * cycle, p["rest"] + (k + 1) * cycle, RAISE)
        for k in range(p["reps"])
    )
    azim = 0.2 if p["plane"] == "front" else 1.45
    for side in _sides(p["side"]):
        tgt = arm_target(side, np.full(len(t), p["elev"]), azim, 0.97)
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.3, -1.0, -0.6], tgt.shape), w)
    return [seg]


def _raise_phrases(p):
    s = p["side"]
    arm = "both arms" if s == "both" else f"{{their}} {s} arm"
    hand = "both hands" if s == "both" else f"{{their}} {s} hand"
    way = "forward" if p["plane"] == "front" else "out to the side"
    if p["elev"] > 2.5:
        where = ["above {their} head", "up high", "straight up"]
        return [
            f"raise {arm} {where[0]}",
            f"lift {arm} {where[1]}",
            f"put {hand} up in the air",
            f"reach {arm} {where[2]}",
            f"raise {arm} {way} and up over {{their}} head",
        ]
    return [
        f"raise {arm} to shoulder height",
        f"lift {arm} {way}",
        f"hold {arm} out {way} at shoulder level",
        f"raise {arm} {way}",
    ]


# --------------------------------------------------------------------------- reach forward


def _reach_sample(rng, u):
    return {
        "side": ["left", "right", "both"][int(rng.integers(3))],
        "lean": lerp(0.0, 0.45, u),
        "elev": lerp(1.1, 2.0, rng.random()),
        "hold": lerp(0.4, 2.0, rng.random()),
        "rest": lerp(0.3, 0.8, rng.random()),
    }


def _reach_make(p):
    total = 2 * p["rest"] + 2 * 0.7 + p["hold"]
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], 0.7)
    for side in _sides(p["side"]):
        az = 0.12 if p["side"] == "both" else -0.05
        tgt = arm_target(side, np.full(len(t), p["elev"] - 0.6 * p["lean"]), az, 0.99)
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.4, -1.0, 0.0], tgt.shape), w)
    seg.pelvis[:, 0] += 0.4 * p["lean"] * w
    seg.spine[:, 0] += 0.6 * p["lean"] * w
    seg.root[:, 2] -= 0.12 * p["lean"] * w
    if p["side"] != "both":
        seg.spine[:, 2] += -SIDES[p["side"]] * 0.2 * w
    return [seg]


def _reach_phrases(p):
    s = p["side"]
    hand = "both hands" if s == "both" else f"{{their}} {s} hand"
    arm = "both arms" if s == "both" else f"{{their}} {s} arm"
    far = " as far as possible" if p["lean"] > 0.3 else ""
    return [
        f"reach forward with {hand}{far}",
        f"stretch {arm} out in front",
        f"reach out ahead with {hand}",
        f"extend {arm} forward{far}",
        f"reach for something in front with {hand}",
    ]


# --------------------------------------------------------------------------- clap


def _clap_sample(rng, u):
    return {
        "freq": lerp(1.2, 3.0, u),
        "reps": int(rng.integers(2, 9)),
        "overhead": bool(rng.random() < 0.3),
        "rest": lerp(0.3, 0.8, rng.random()),
    }


def _clap_make(p):
    dur = p["reps"] / p["freq"]
    total = 2 * p["rest"] + 2 * RAISE + dur
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], RAISE)
    ph = np.clip(t - p["rest"] - RAISE, 0, dur)
    gap = 0.07 + 0.25 * (1 - np.cos(2 * np.pi * p["freq"] * ph)) / 2
    gap = np.where((t > p["rest"] + RAISE) & (t < total - p["rest"] - RAISE), gap, 0.32)
    center = (0.0, 0.5, 0.12) if p["overhead"] else (0.0, -0.05, 0.36)
    for side in SIDES:
        pts = np.stack(
            [SIDES[side] * gap / 2, np.full(len(t), center[1]), np.full(len(t), center[2])], -1
        )
        tgt = pts - SHOULDER_IN_CHEST[side]
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.8, -1.0, -0.3], tgt.shape), w)
    return [seg]


def _clap_phrases(p):
    n = times_word(p["reps"]) if p["reps"] <= 4 else "several times"
    if p["overhead"]:
        return [
            "clap {their} hands above {their} head",
            f"clap overhead {n}",
            "raise {their} hands and clap above {their} head",
            "clap with {their} arms up high",
        ]
    fast = "quickly" if p["freq"] > 2.4 else ("slowly" if p["freq"] < 1.7 else "")
    return [
        adv(f"clap {{their}} hands {n}", fast),
        "clap",
        "applaud",
        adv("clap {their} hands together", fast),
        f"clap {n} in front of {{their}} chest",
    ]


# --------------------------------------------------------------------------- punch


def _punch_sample(rng, u):
    return {
        "side": ["left", "right", "alternate"][int(rng.integers(3))],
        "period": lerp(0.35, 0.8, u),
        "reps": int(rng.integers(1, 7)),
        "first": side_of(rng),
        "rest": lerp(0.3, 0.7, rng.random()),
    }


def _punch_make(p):
    guard_t = 0.45
    total = 2 * p["rest"] + 2 * guard_t + p["reps"] * p["period"]
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], guard_t)
    start = p["rest"] + guard_t
    ext = {s: np.zeros(len(t)) for s in SIDES}
    for k in range(p["reps"]):
        side = (
            p["side"]
            if p["side"] != "alternate"
            else (p["first"] if k % 2 == 0 else ("left" if p["first"] == "right" else "right"))
        )
        t0 = start + k * p["period"]
        ext[side] += ramp(t, t0, t0 + 0.4 * p["period"]) * (
            1 - ramp(t, t0 + 0.45 * p["period"], t0 + p["period"])
        )
    for side in SIDES:
        guard = _chest_point(side, (SIDES[side] * 0.13, 0.12, 0.24))
        hit = arm_target(side, np.pi / 2 + 0.05, -0.15, 1.0)
        e = ext[side][:, None]
        tgt = guard * (1 - e) + hit * e
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.6, -1.0, -0.2], tgt.shape), w)
        seg.spine[:, 2] += -SIDES[side] * 0.3 * ext[side]
        seg.pelvis[:, 2] += -SIDES[side] * 0.1 * ext[side]
    return [seg]


def _punch_phrases(p):
    n = p["reps"]
    if p["side"] == "alternate":
        a, b = p["first"], ("left" if p["first"] == "right" else "right")
        return [
            f"throw {a} and {b} punches",
            "punch forward with both fists in turn",
            f"alternate {a} and {b} jabs",
            "throw a combination of punches",
            "box, punching the air with both hands",
        ]
    s = p["side"]
    many = "a punch" if n == 1 else f"{n} punches" if n <= 4 else "several punches"
    return [
        f"punch forward with the {s} fist",
        f"throw {many} with {{their}} {s} hand",
        adv(f"jab with {{their}} {s} hand", times_word(n) if n <= 3 else ""),
        f"punch the air with {{their}} {s} arm",
        f"strike forward with the {s} fist",
    ]


# --------------------------------------------------------------------------- salute


def _salute_sample(rng, u):
    return {
        "side": "right" if rng.random() < 0.8 else "left",
        "hold": lerp(0.6, 3.0, u),
        "rest": lerp(0.4, 0.9, rng.random()),
    }


def _salute_make(p):
    total = 2 * p["rest"] + 2 * 0.5 + p["hold"]
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], 0.5)
    side = p["side"]
    tgt = np.broadcast_to(_chest_point(side, (SIDES[side] * 0.17, 0.3, 0.14)), (len(t), 3))
    blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 1.0, 0.1, 0.5], tgt.shape), w)
    seg.spine[:, 0] -= 0.04 * w
    seg.neck[:, 1] -= 0.08 * w
    return [seg]


def _salute_phrases(p):
    s = p["side"]
    return [
        f"salute with the {s} hand",
        f"give a military salute with {{their}} {s} hand",
        f"raise {{their}} {s} hand to {{their}} forehead in a salute",
        f"stand at attention and salute with the {s} hand",
        f"salute, touching {{their}} brow with the {s} hand",
    ]


# --------------------------------------------------------------------------- arm circles


def _circles_sample(rng, u):
    return {
        "size": lerp(0.2, 0.7, u),
        "dir": "forward" if rng.random() < 0.5 else "backward",
        "reps": int(rng.integers(2, 7)),
        "freq": lerp(0.7, 1.5, rng.random()),
        "side": ["both", "both", "left", "right"][int(rng.integers(4))],
        "rest": lerp(0.3, 0.7, rng.random()),
    }


def _circles_make(p):
    dur = p["reps"] / p["freq"]
    total = 2 * p["rest"] + 2 * RAISE + dur
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], RAISE)
    ph = (
        2
        * np.pi
        * p["freq"]
        * np.clip(t - p["rest"] - RAISE, 0, dur)
        * (1 if p["dir"] == "forward" else -1)
    )
    amp = (
        p["size"]
        * ramp(t, p["rest"] + 0.3, p["rest"] + RAISE + 0.3)
        * (1 - ramp(t, total - p["rest"] - RAISE - 0.3, total - p["rest"] - 0.3))
    )
    for side in _sides(p["side"]):
        lat = np.array([SIDES[side], 0.0, 0.0])
        d = lat + amp[:, None] * (
            np.cos(ph)[:, None] * [0, 1.0, 0] + np.sin(ph)[:, None] * [0, 0, 1.0]
        )
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        tgt = d * 0.98 * ARM[side]
        blend_arm(seg, side, tgt, np.broadcast_to([0.0, -1.0, -0.3], tgt.shape), w)
    return [seg]


def _circles_phrases(p):
    d, s = p["dir"], p["side"]
    arms = "both arms" if s == "both" else f"{{their}} {s} arm"
    big = "big" if p["size"] > 0.45 else "small"
    return [
        f"make {d} circles with {arms}",
        f"circle {arms} {d}",
        f"do {big} arm circles {d}",
        f"rotate {arms} in {big} {d} circles",
        f"hold {arms} out and swing {'them' if s == 'both' else 'it'} in circles",
    ]


# --------------------------------------------------------------------------- look around


def _look_sample(rng, u):
    return {
        "amp": lerp(0.5, 1.2, u),
        "first": side_of(rng),
        "reps": int(rng.integers(1, 3)),
        "period": lerp(1.6, 3.0, rng.random()),
        "rest": lerp(0.3, 0.7, rng.random()),
    }


def _look_make(p):
    total = 2 * p["rest"] + p["reps"] * p["period"]
    seg, t = base(total)
    ph = np.clip(t - p["rest"], 0, p["reps"] * p["period"]) / p["period"]
    yaw = p["amp"] * np.sin(2 * np.pi * ph) * (1 if p["first"] == "left" else -1)
    seg.neck[:, 0] += 0.7 * yaw
    seg.spine[:, 2] += 0.3 * yaw
    seg.neck[:, 1] -= 0.08 * np.abs(np.sin(2 * np.pi * ph))
    return [seg]


def _look_phrases(p):
    a, b = p["first"], ("left" if p["first"] == "right" else "right")
    return [
        "look around",
        f"look to the {a} and then to the {b}",
        f"turn {{their}} head {a} and {b}",
        "glance around",
        f"look over {{their}} {a} shoulder, then the {b}",
        "look around curiously",
    ]


# --------------------------------------------------------------------------- stretch


def _stretch_sample(rng, u):
    return {
        "lean": lerp(0.1, 0.4, u),
        "first": side_of(rng),
        "tiptoe": bool(rng.random() < 0.5),
        "hold": lerp(0.6, 1.5, rng.random()),
        "sides": bool(rng.random() < 0.6),
        "rest": lerp(0.3, 0.7, rng.random()),
    }


def _stretch_make(p):
    up = 0.8
    side_t = 2 * (2 * 0.6 + p["hold"]) if p["sides"] else 0.0
    total = 2 * p["rest"] + 2 * up + p["hold"] + side_t
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], up)
    for side in SIDES:
        tgt = arm_target(side, np.full(len(t), 2.95), 0.35, 0.99)
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.4, -1.0, -0.5], tgt.shape), w)
    seg.spine[:, 0] -= 0.12 * w
    seg.neck[:, 1] -= 0.2 * w
    if p["tiptoe"]:
        seg.root[:, 1] += 0.05 * window(t, p["rest"] + 0.3, p["rest"] + up + p["hold"] + 0.3, 0.5)
    if p["sides"]:
        t0 = p["rest"] + up + p["hold"]
        one = 2 * 0.6 + p["hold"]
        sgn = 1 if p["first"] == "left" else -1
        lean = (
            sgn
            * p["lean"]
            * (window(t, t0, t0 + one, 0.6) - window(t, t0 + one, t0 + 2 * one, 0.6))
        )
        seg.spine[:, 1] += lean
        seg.root[:, 0] -= 0.15 * lean
    return [seg]


def _stretch_phrases(p):
    out = [
        "stretch {their} arms above {their} head",
        "reach up high and stretch",
        "stretch upward with both arms",
        "raise both arms and stretch",
    ]
    if p["tiptoe"]:
        out.append("stretch up onto {their} toes with arms overhead")
    if p["sides"]:
        a, b = p["first"], ("left" if p["first"] == "right" else "right")
        out += [
            f"stretch overhead, then lean to the {a} and to the {b}",
            f"do a side stretch to the {a} and then the {b}",
        ]
    return out


FAMILIES = [
    Family(
        "wave_left", _wave_sample("left"), _wave_make, _wave_phrases, "amp", mirror="wave_right"
    ),
    Family(
        "wave_right", _wave_sample("right"), _wave_make, _wave_phrases, "amp", mirror="wave_left"
    ),
    Family("wave_both", _wave_sample("both"), _wave_make, _wave_phrases, "amp"),
    Family("raise_one_arm", _raise_sample(False), _raise_make, _raise_phrases, "elev"),
    Family("raise_both_arms", _raise_sample(True), _raise_make, _raise_phrases, "elev"),
    Family("reach_forward", _reach_sample, _reach_make, _reach_phrases, "lean"),
    Family("clap", _clap_sample, _clap_make, _clap_phrases, "freq"),
    Family("punch", _punch_sample, _punch_make, _punch_phrases, "period"),
    Family("salute", _salute_sample, _salute_make, _salute_phrases, "hold"),
    Family("arm_circles", _circles_sample, _circles_make, _circles_phrases, "size"),
    Family("look_around", _look_sample, _look_make, _look_phrases, "amp"),
    Family("stretch", _stretch_sample, _stretch_make, _stretch_phrases, "lean"),
]
