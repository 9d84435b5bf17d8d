"""Whole-body families on the ground: squat, crouch, lunge, bow, kick, dance sway."""

from __future__ import annotations

import numpy as np

from train.data.synth.body import FLAT_PITCH, SHOULDER_IN_CHEST, SIDES
from train.data.synth.captions import count_word, times_word
from train.data.synth.family import Family, adv, lerp, other, side_of
from train.data.synth.motion import (
    arm_target,
    base,
    blend_arm,
    minjerk,
    neutral_toe,
    ramp,
    step_foot,
    window,
)


def _reps_bumps(t, start, period, reps, rise=0.45):
    """Sum of smooth 0-1-0 bumps, one per repetition."""
    return sum(
        window(t, start + k * period, start + (k + 1) * period, rise * period) for k in range(reps)
    )


# --------------------------------------------------------------------------- squat


def _squat_sample(rng, u):
    return {
        "depth": lerp(0.2, 0.42, u),
        "reps": int(rng.integers(1, 6)),
        "period": lerp(1.4, 2.6, rng.random()),
        "arms": "forward" if rng.random() < 0.6 else "hips",
        "rest": lerp(0.3, 0.7, rng.random()),
    }


def _squat_make(p):
    total = 2 * p["rest"] + p["reps"] * p["period"]
    seg, t = base(total)
    w = _reps_bumps(t, p["rest"], p["period"], p["reps"])
    seg.root[:, 1] -= p["depth"] * w
    seg.root[:, 2] -= 0.35 * p["depth"] * w
    seg.pelvis[:, 0] += 1.1 * p["depth"] * w
    seg.spine[:, 0] += 0.5 * p["depth"] * w
    seg.neck[:, 1] -= 0.8 * p["depth"] * w
    for side in SIDES:
        if p["arms"] == "forward":
            tgt = arm_target(side, np.full(len(t), np.pi / 2 - 0.1), 0.1, 0.97)
            blend_arm(
                seg,
                side,
                tgt,
                np.broadcast_to([0.0, -1.0, -0.2], tgt.shape),
                np.clip(w * 1.6, 0, 1),
            )
        else:
            tgt = np.broadcast_to(
                (SIDES[side] * 0.19, -0.33, -0.02) - SHOULDER_IN_CHEST[side], (len(t), 3)
            )
            blend_arm(
                seg,
                side,
                tgt,
                np.broadcast_to([SIDES[side], 0.0, -0.4], tgt.shape),
                window(t, 0.1, total - 0.1, 0.3),
            )
    return [seg]


def _squat_phrases(p):
    n = p["reps"]
    many = "a squat" if n == 1 else f"{count_word(n)} squats"
    deep = "deep " if p["depth"] > 0.35 else ""
    out = [
        f"do {many}",
        "squat down and stand back up",
        adv("bend {their} knees into a squat", times_word(n) if n <= 3 else ""),
        f"perform {many}",
        f"do {deep}squats" if n > 1 else f"do a {deep}squat",
    ]
    if p["arms"] == "forward":
        out.append("squat with {their} arms stretched out in front")
    else:
        out.append("squat with {their} hands on {their} hips")
    return out


# --------------------------------------------------------------------------- crouch


def _crouch_sample(rng, u):
    return {
        "depth": lerp(0.4, 0.55, u),
        "hold": lerp(0.8, 3.0, rng.random()),
        "rest": lerp(0.3, 0.7, rng.random()),
    }


def _crouch_make(p):
    down = 0.8
    total = 2 * p["rest"] + 2 * down + p["hold"]
    seg, t = base(total)
    w = window(t, p["rest"], total - p["rest"], down)
    seg.root[:, 1] -= p["depth"] * w
    seg.root[:, 2] -= 0.28 * p["depth"] * w
    seg.pelvis[:, 0] += 0.9 * w
    seg.spine[:, 0] += 0.35 * w
    seg.neck[:, 1] -= 0.7 * w
    for side in SIDES:
        seg.feet[side].pitch += 0.35 * w  # up on the balls of the feet
        tgt = arm_target(side, np.full(len(t), 0.5), 0.25, 0.85)
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.3, -0.3, -1.0], tgt.shape), w)
    return [seg]


def _crouch_phrases(p):
    return [
        "crouch down",
        "crouch low to the ground and stand up again",
        "squat down low and stay there for a moment",
        "duck down low",
        "get down into a crouch, then rise",
    ]


# --------------------------------------------------------------------------- lunge


def _lunge_sample(rng, u):
    return {
        "side": side_of(rng),
        "depth": lerp(0.18, 0.36, u),
        "length": lerp(0.5, 0.8, rng.random()),
        "reps": int(rng.integers(1, 3)),
        "hold": lerp(0.3, 1.2, rng.random()),
        "rest": lerp(0.3, 0.6, rng.random()),
    }


def _lunge_make(p):
    step, sink = 0.55, 0.5
    one = 2 * step + 2 * sink + p["hold"]
    total = 2 * p["rest"] + p["reps"] * one
    seg, t = base(total)
    lead = p["side"]
    home = neutral_toe(lead)
    fwd = home + [0.0, 0.0, p["length"]]
    w = np.zeros(len(t))
    for k in range(p["reps"]):
        t0 = p["rest"] + k * one
        step_foot(seg, lead, t, t0, t0 + step, fwd, lift=0.08)
        step_foot(seg, lead, t, t0 + one - step, t0 + one, home, lift=0.08)
        w += window(t, t0 + step, t0 + one - step, sink)
        seg.root[:, 2] += 0.45 * p["length"] * window(t, t0 + 0.15, t0 + one - 0.15, step + 0.1)
    back = other(lead)
    seg.feet[back].pitch += 0.75 * w
    seg.root[:, 1] -= p["depth"] * w
    seg.spine[:, 0] -= 0.05 * w
    for side in SIDES:
        tgt = np.broadcast_to(
            (SIDES[side] * 0.19, -0.33, -0.02) - SHOULDER_IN_CHEST[side], (len(t), 3)
        )
        blend_arm(
            seg,
            side,
            tgt,
            np.broadcast_to([SIDES[side], 0.0, -0.4], tgt.shape),
            np.clip(w * 1.5, 0, 1),
        )
    return [seg]


def _lunge_phrases(p):
    s, n = p["side"], p["reps"]
    return [
        f"lunge forward with the {s} leg",
        f"step forward into a lunge on {{their}} {s} leg",
        f"do {'a lunge' if n == 1 else 'two lunges'} leading with the {s} foot",
        f"take a big step forward with the {s} foot and sink down",
        f"lunge ahead on {{their}} {s} leg and step back",
    ]


# --------------------------------------------------------------------------- bow


def _bow_sample(rng, u):
    return {
        "angle": lerp(0.35, 1.2, u),
        "hold": lerp(0.3, 1.8, rng.random()),
        "reps": int(rng.integers(1, 3)),
        "arms": "sides" if rng.random() < 0.6 else "hang",
        "rest": lerp(0.3, 0.8, rng.random()),
    }


def _bow_make(p):
    go = 0.7
    one = 2 * go + p["hold"]
    total = 2 * p["rest"] + p["reps"] * one
    seg, t = base(total)
    w = sum(window(t, p["rest"] + k * one, p["rest"] + (k + 1) * one, go) for k in range(p["reps"]))
    a = p["angle"]
    seg.pelvis[:, 0] += 0.55 * a * w
    seg.spine[:, 0] += 0.45 * a * w
    seg.neck[:, 1] += 0.15 * w
    seg.root[:, 2] -= 0.12 * a * w
    seg.root[:, 1] -= 0.02 * a * w
    for side in SIDES:
        elev = (0.1 if p["arms"] == "sides" else a * 0.95) + 0 * w
        tgt = arm_target(side, elev, 1.2 if p["arms"] == "sides" else 0.2, 0.95)
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.2, 0.0, -1.0], tgt.shape), w)
    return [seg]


def _bow_phrases(p):
    deep = "deeply" if p["angle"] > 0.9 else ("slightly" if p["angle"] < 0.55 else "")
    n = times_word(p["reps"]) if p["reps"] > 1 else ""
    return [
        adv("bow", (deep + " " + n).strip()),
        adv("take a bow", n),
        adv("bend forward at the waist in a bow", n),
        adv("bow politely", n),
        "bow down and straighten up again",
    ]


# --------------------------------------------------------------------------- kick


def _kick_sample(rng, u):
    return {
        "side": side_of(rng),
        "height": lerp(0.35, 1.0, u),
        "reps": int(rng.integers(1, 4)),
        "period": lerp(1.2, 1.8, rng.random()),
        "rest": lerp(0.3, 0.6, rng.random()),
    }


def _kick_make(p):
    shift = 0.45
    total = 2 * p["rest"] + 2 * shift + p["reps"] * p["period"]
    seg, t = base(total)
    kick, stand = p["side"], other(p["side"])
    s = SIDES[kick]
    w = window(t, p["rest"], total - p["rest"], shift)
    seg.root[:, 0] += SIDES[stand] * 0.075 * w
    f = seg.feet[kick]
    home = f.toe[0].copy()
    for k in range(p["reps"]):
        t0 = p["rest"] + shift + k * p["period"]
        P = p["period"]
        keys = [
            (t0, home),
            (t0 + 0.3 * P, np.array([s * 0.1, 0.3 + 0.2 * p["height"], 0.22])),
            (t0 + 0.45 * P, np.array([s * 0.09, p["height"], 0.5 + 0.25 * p["height"]])),
            (t0 + 0.62 * P, np.array([s * 0.1, 0.3 + 0.2 * p["height"], 0.22])),
            (t0 + 0.92 * P, home),
        ]
        for (ta, pa), (tb, pb) in zip(keys[:-1], keys[1:], strict=True):
            m = (t >= ta) & (t < tb)
            sm = minjerk((t[m] - ta) / (tb - ta))[:, None]
            f.toe[m] = pa * (1 - sm) + pb * sm
            f.planted[m] = False
        up = window(t, t0, t0 + 0.92 * P, 0.3 * P)
        f.pitch = np.where(up > 0, FLAT_PITCH[kick] - 0.35 * up * (1 - np.cos(np.pi * up)), f.pitch)
        seg.spine[:, 0] -= 0.22 * p["height"] * window(t, t0 + 0.2 * P, t0 + 0.75 * P, 0.2 * P)
    for side in SIDES:
        guard = (SIDES[side] * 0.14, 0.08, 0.25) - SHOULDER_IN_CHEST[side]
        tgt = np.broadcast_to(guard, (len(t), 3))
        blend_arm(seg, side, tgt, np.broadcast_to([SIDES[side] * 0.6, -1.0, -0.2], tgt.shape), w)
    return [seg]


def _kick_phrases(p):
    s, n = p["side"], p["reps"]
    high = "high " if p["height"] > 0.8 else ""
    return [
        f"kick forward with the {s} leg",
        f"do a {high}front kick with {{their}} {s} leg",
        adv(f"kick {high}with the {s} foot", times_word(n) if n > 1 else ""),
        f"lift {{their}} {s} knee and kick out",
        f"throw a {high}kick with {{their}} {s} foot",
    ]


# --------------------------------------------------------------------------- dance sway


def _dance_sample(rng, u):
    return {
        "amp": lerp(0.04, 0.1, u),
        "tempo": lerp(0.5, 1.1, rng.random()),
        "reps": int(rng.integers(2, 7)),
        "arms": bool(rng.random() < 0.7),
        "first": side_of(rng),
        "rest": lerp(0.3, 0.6, rng.random()),
    }


def _dance_make(p):
    dur = p["reps"] / p["tempo"]
    total = 2 * p["rest"] + dur
    seg, t = base(total)
    on = ramp(t, p["rest"], p["rest"] + 0.5) * (
        1 - ramp(t, total - p["rest"] - 0.5, total - p["rest"])
    )
    ph = 2 * np.pi * p["tempo"] * np.clip(t - p["rest"], 0, dur)
    sgn = 1 if p["first"] == "left" else -1
    sway = sgn * np.sin(ph) * on
    seg.root[:, 0] += p["amp"] * sway
    seg.root[:, 1] -= 0.035 * (1 - np.cos(2 * ph)) / 2 * on
    seg.pelvis[:, 1] -= 0.12 * sway
    seg.spine[:, 1] += 0.2 * sway
    seg.neck[:, 0] += 0.1 * sway
    if p["arms"]:
        for side in SIDES:
            tgt = arm_target(side, 1.0 + 0.25 * np.sin(ph + SIDES[side]), 0.6 + 0.35 * sway, 0.75)
            blend_arm(
                seg, side, tgt, np.broadcast_to([SIDES[side] * 0.5, -1.0, -0.4], tgt.shape), on
            )
    return [seg]


def _dance_phrases(p):
    out = [
        "sway from side to side",
        "dance, swaying {their} hips",
        "groove side to side to the music",
        f"do a little dance, swaying {p['first']} and right"
        if p["first"] == "left"
        else "do a little dance, swaying right and left",
        "dance in place, rocking side to side",
    ]
    if p["arms"]:
        out.append("dance and sway with {their} arms moving")
    return out


FAMILIES = [
    Family("squat", _squat_sample, _squat_make, _squat_phrases, "depth"),
    Family("crouch", _crouch_sample, _crouch_make, _crouch_phrases, "depth"),
    Family("lunge", _lunge_sample, _lunge_make, _lunge_phrases, "depth"),
    Family("bow", _bow_sample, _bow_make, _bow_phrases, "angle"),
    Family("kick", _kick_sample, _kick_make, _kick_phrases, "height"),
    Family("dance_sway", _dance_sample, _dance_make, _dance_phrases, "amp"),
]
