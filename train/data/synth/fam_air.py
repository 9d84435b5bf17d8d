"""Jumping, hopping, spinning and acrobatic families, and the kung-fu sequence."""

from __future__ import annotations

import numpy as np

from sim.human_skeleton import FPS
from train.data.synth.body import SHOULDER_IN_CHEST, SIDES, mv, rot_y
from train.data.synth.captions import count_word, times_word
from train.data.synth.family import Family, lerp, other, side_of
from train.data.synth.jumps import Ground, add_flip, ballistic, stance_toe
from train.data.synth.motion import (
    Seg,
    arm_target,
    base,
    blend_arm,
    minjerk,
    neutral_toe,
    ramp,
    stand_height,
    step_foot,
    window,
)


def _both(x=0.0, z=0.0, width=None):
    return {s: stance_toe(s, x, z, width) for s in SIDES}


def _swing_arms(seg: Seg, grounds: list[Ground], flights: list[float], up: float = 2.6) -> None:
    """Arms back while crouching, swung up into each flight, down again on landing."""
    t = np.arange(seg.n) / FPS
    elev = np.zeros(seg.n)
    k = 0.0
    for i, gr in enumerate(grounds):
        if i < len(flights):
            a = k + gr.duration * 0.35
            b = k + gr.duration + flights[i] * 0.4
            back = window(t, k + 0.05, k + gr.duration * 0.75, gr.duration * 0.3)
            elev += -0.5 * back * (1 - ramp(t, a, a + 0.3)) + up * window(
                t, k + gr.duration * 0.6, b + flights[i] * 0.6 + 0.3, 0.3
            )
            k += gr.duration + flights[i]
    for side in SIDES:
        tgt = arm_target(side, np.abs(elev) + 0.1, np.where(elev >= 0, 0.35, np.pi - 0.2), 0.93)
        blend_arm(
            seg,
            side,
            tgt,
            np.broadcast_to([SIDES[side] * 0.3, -1.0, -0.5], tgt.shape),
            np.clip(np.abs(elev) * 3, 0, 1),
        )


# --------------------------------------------------------------------------- jumps


def _jump_sample(forward: bool):
    def sample(rng, u):
        p = {
            "flight": lerp(0.28, 0.55, u),
            "reps": int(rng.integers(1, 4)),
            "depth": lerp(0.12, 0.25, rng.random()),
            "arms": bool(rng.random() < 0.7),
        }
        if forward:
            p["dist"] = lerp(0.4, 1.2, rng.random())
        return p

    return sample


def _jump_make(p):
    d = p.get("dist", 0.0)
    grounds = [Ground(0.9, (0.0, 0.0), _both(), depth=p["depth"])]
    for k in range(1, p["reps"] + 1):
        last = k == p["reps"]
        grounds.append(
            Ground(
                1.0 if last else 0.55,
                (0.0, k * d),
                _both(0.0, k * d),
                depth=p["depth"] * (1.0 if last else 0.8),
            )
        )
    flights = [p["flight"]] * p["reps"]
    seg = ballistic(grounds, flights, tuck=0.12)
    seg.pelvis[:, 0] += 0.15 * (stand_height() - seg.root[:, 1]).clip(0, None) / 0.2
    if p["arms"]:
        _swing_arms(seg, grounds, flights)
    return [seg]


def _jump_phrases(p):
    n = p["reps"]
    high = "high " if p["flight"] > 0.45 else ""
    if "dist" in p:
        far = "far " if p["dist"] > 0.9 else ""
        return [
            f"jump {far}forward" + (f" {times_word(n)}" if n > 1 else ""),
            "leap forward",
            f"do {count_word(n)} broad jumps forward" if n > 1 else "do a broad jump",
            "jump ahead with both feet",
            f"hop forward on both feet {times_word(n)}",
        ]
    return [
        f"jump {high}in place" + (f" {times_word(n)}" if n > 1 else ""),
        "jump straight up",
        "jump up and down",
        f"do {count_word(n)} vertical jumps" if n > 1 else "do a vertical jump",
        "leap up on the spot",
    ]


# --------------------------------------------------------------------------- hop on one foot


def _hop_sample(rng, u):
    return {
        "side": side_of(rng),
        "flight": lerp(0.18, 0.32, u),
        "reps": int(rng.integers(2, 9)),
        "step": lerp(0.0, 0.25, rng.random()),
    }


def _hop_make(p):
    hop, free = p["side"], other(p["side"])
    x = SIDES[hop] * 0.07
    grounds = [Ground(0.9, (x * 0.6, 0.0), _both(), depth=0.1)]
    for k in range(1, p["reps"] + 1):
        z = k * p["step"]
        grounds.append(
            Ground(
                0.3,
                (x, z),
                {hop: stance_toe(hop, 0.0, z), free: None},
                depth=0.06,
                held={free: np.array([SIDES[free] * 0.08, -0.55, -0.2])},
            )
        )
    zf = p["reps"] * p["step"]
    grounds.append(
        Ground(0.9, (0.0, zf + p["step"] * 0.5), _both(0.0, zf + p["step"] * 0.5), depth=0.1)
    )
    flights = [p["flight"]] * (p["reps"] + 1)
    seg = ballistic(grounds, flights, tuck=0.05)
    for side in SIDES:
        tgt = arm_target(side, np.full(seg.n, 0.6), 1.3, 0.8)
        blend_arm(
            seg,
            side,
            tgt,
            np.broadcast_to([SIDES[side] * 0.3, -1.0, -0.5], tgt.shape),
            window(np.arange(seg.n) / FPS, 0.5, seg.n / FPS - 0.4, 0.4),
        )
    return [seg]


def _hop_phrases(p):
    s, n = p["side"], p["reps"]
    fwd = " forward" if p["step"] > 0.1 else ""
    return [
        f"hop on {{their}} {s} foot{fwd}",
        f"hop on one leg, the {s} one",
        f"hop {times_word(n) if n <= 4 else 'several times'} on the {s} foot",
        f"balance on the {s} leg and hop{fwd}",
        f"jump on {{their}} {s} foot with the {other(s)} foot raised",
    ]


# --------------------------------------------------------------------------- jumping jacks


def _jacks_sample(rng, u):
    return {
        "rate": lerp(0.7, 1.3, u),
        "reps": int(rng.integers(2, 9)),
        "wide": lerp(0.42, 0.6, rng.random()),
    }


def _jacks_make(p):
    period = 1.0 / p["rate"]
    fl, gr = 0.3 * period, 0.2 * period
    grounds = [Ground(0.8, (0.0, 0.0), _both(), depth=0.08)]
    for k in range(p["reps"]):
        grounds.append(Ground(gr, (0.0, 0.0), _both(width=p["wide"]), depth=0.06))
        grounds.append(Ground(gr if k < p["reps"] - 1 else 0.8, (0.0, 0.0), _both(), depth=0.06))
    flights = [fl] * (2 * p["reps"])
    seg = ballistic(grounds, flights, tuck=0.03)
    width = np.abs(seg.feet["left"].toe[:, 0] - seg.feet["right"].toe[:, 0])
    base_w = width[0]
    spread = np.clip((width - base_w) / max(p["wide"] - 0.17, 1e-3), 0, 1)
    for side in SIDES:
        tgt = arm_target(side, 0.15 + 2.75 * spread, 1.45, 0.96)
        blend_arm(seg, side, tgt, np.broadcast_to([0.0, -1.0, -0.6], tgt.shape), np.ones(seg.n))
    return [seg]


def _jacks_phrases(p):
    n = p["reps"]
    return [
        "do jumping jacks",
        f"do {count_word(n)} jumping jacks",
        "perform star jumps",
        "jump with legs apart and arms overhead, then back together",
        f"do jumping jacks {'quickly' if p['rate'] > 1.1 else 'at a steady pace'}",
    ]


# --------------------------------------------------------------------------- spin


def _spin_sample(rng, u):
    return {
        "side": side_of(rng),
        "dur": lerp(0.7, 1.6, u),
        "angle": 2 * np.pi if rng.random() < 0.7 else np.pi,
        "rest": lerp(0.3, 0.6, rng.random()),
    }


def _spin_make(p):
    shift, settle = 0.45, 0.55
    total = 2 * p["rest"] + shift + p["dur"] + settle
    seg, t = base(total)
    piv, free = p["side"], other(p["side"])
    sgn = 1.0 if piv == "left" else -1.0
    delta = sgn * p["angle"]
    toe = seg.feet[piv].toe[0].copy()
    t0, t1 = p["rest"] + shift, p["rest"] + shift + p["dur"]
    yaw = delta * minjerk((t - t0) / p["dur"])
    c0 = np.array([toe[0] * 0.85, 0.0, toe[2] - 0.1])  # pelvis over the ball of the pivot foot
    over = c0 - toe * [1, 0, 1]
    center = toe * [1, 0, 1] + mv(rot_y(yaw), over)
    final = toe * [1, 0, 1] + mv(rot_y(np.array(delta)), -toe * [1, 0, 1])
    w_in = ramp(t, p["rest"], t0)
    w_out = ramp(t, t1, t1 + settle * 0.9)
    xz = (center * w_in[:, None]) * (1 - w_out[:, None]) + final * w_out[:, None]
    seg.root[:, [0, 2]] = xz[:, [0, 2]]
    seg.root[:, 1] += 0.03 * window(t, t0 - 0.2, t1 + 0.2, 0.2)
    seg.yaw = yaw
    fp = seg.feet[piv]
    fp.yaw = fp.yaw + yaw
    fp.pitch = fp.pitch + 0.5 * window(t, t0 - 0.25, t1 + 0.15, 0.25)
    ff = seg.feet[free]
    lift_a, lift_b = t0 - 0.15, t1 + 0.05
    rel_up = np.array([SIDES[free] * 0.02, -0.48, 0.12])
    home = ff.toe[0].copy()
    land = final + mv(rot_y(np.array(delta)), home)
    up = window(t, lift_a, lift_b + 0.3, 0.25)
    held = (
        seg.root * [1, 0, 1]
        + mv(rot_y(yaw), np.broadcast_to(rel_up, (len(t), 3)))
        + [0, 1, 0] * seg.root[:, 1:2]
    )
    ground = np.where((t < lift_a + 0.2)[:, None], home, land)
    ff.toe = ground * (1 - up[:, None]) + held * up[:, None]
    ff.toe[:, 1] = np.maximum(ff.toe[:, 1], 0.0)
    ff.yaw = (
        np.where(t < lift_a + 0.2, ff.yaw, ff.yaw + delta) * (1 - up)
        + (yaw + SIDES[free] * 0.09) * up
    )
    ff.planted = np.repeat((up < 1e-9)[:, None], 2, axis=1)
    for side in SIDES:
        tgt = np.broadcast_to(
            (SIDES[side] * 0.15, -0.05, 0.3) - SHOULDER_IN_CHEST[side], (len(t), 3)
        )
        blend_arm(
            seg,
            side,
            tgt,
            np.broadcast_to([SIDES[side], -0.3, 0.0], tgt.shape),
            window(t, t0 - 0.3, t1 + 0.3, 0.3),
        )
    seg.end = (float(final[0]), float(final[2]), float(delta))
    return [seg]


def _spin_phrases(p):
    s = p["side"]
    rot = "counterclockwise" if s == "left" else "clockwise"
    if p["angle"] < 4:
        return [
            f"spin halfway around to the {s}",
            f"pivot on the {s} foot to face backward",
            f"do a half spin {rot}",
            f"spin around {rot} to face the other way",
        ]
    fast = " quickly" if p["dur"] < 1.0 else ""
    return [
        f"spin around{fast}",
        f"spin in a full circle to the {s}",
        f"do a pirouette on {{their}} {s} foot",
        f"twirl around {rot}",
        f"spin {rot} on one foot",
    ]


# --------------------------------------------------------------------------- backflip


def _flip_sample(rng, u):
    return {
        "flight": lerp(0.72, 0.85, u),
        "travel": lerp(0.1, 0.4, rng.random()),
        "depth": lerp(0.22, 0.3, rng.random()),
    }


def _flip_make(p):
    grounds = [
        Ground(1.0, (0.0, 0.0), _both(), depth=p["depth"]),
        Ground(1.1, (0.0, -p["travel"]), _both(0.0, -p["travel"]), depth=p["depth"]),
    ]
    seg = ballistic(grounds, [p["flight"]], tuck=0.1)
    a = int(round(1.0 * FPS))
    b = a + max(2, int(round(p["flight"] * FPS)))
    _swing_arms(seg, grounds, [p["flight"]], up=2.8)
    add_flip(seg, a, b, turns=-1.0)
    return [seg]


def _flip_phrases(p):
    return [
        "do a backflip",
        "perform a back flip",
        "flip over backwards",
        "jump and flip backwards, landing on {their} feet",
        "do a standing back somersault",
        "jump up and do a backward flip",
    ]


# --------------------------------------------------------------------------- kung fu


def _kungfu_sample(rng, u):
    return {
        "punches": int(rng.integers(2, 6)),
        "depth": lerp(0.12, 0.24, u),
        "lead": side_of(rng),
        "first": side_of(rng),
        "period": lerp(0.45, 0.7, rng.random()),
        "block": bool(rng.random() < 0.5),
    }


def _kungfu_make(p):
    step, sink = 0.5, 0.5
    n = p["punches"]
    t_block = 0.9 if p["block"] else 0.0
    body = n * p["period"] + t_block
    total = 0.4 + step + sink + body + sink + step + 1.0 + 0.4
    seg, t = base(total)
    lead = p["lead"]
    home = neutral_toe(lead)
    wide = home + [SIDES[lead] * 0.32, 0, 0]
    a = 0.4
    step_foot(seg, lead, t, a, a + step, wide, lift=0.07)
    b = total - 0.4 - 1.0 - step
    step_foot(seg, lead, t, b, b + step, home, lift=0.07)
    stance = window(t, a + 0.2, b + step - 0.1, sink + 0.2)
    seg.root[:, 0] += SIDES[lead] * 0.16 * stance
    seg.root[:, 1] -= p["depth"] * window(t, a + step, b, sink)
    chamber = window(t, a, b + step, 0.5)
    ext = {s: np.zeros(len(t)) for s in SIDES}
    t0 = a + step + sink
    for k in range(n):
        side = p["first"] if k % 2 == 0 else other(p["first"])
        tk = t0 + k * p["period"]
        ext[side] += ramp(t, tk, tk + 0.35 * p["period"]) * (
            1 - ramp(t, tk + 0.45 * p["period"], tk + p["period"])
        )
    blk = window(t, t0 + n * p["period"], t0 + body, 0.3) if p["block"] else np.zeros(len(t))
    sal = window(t, b + step, total - 0.4, 0.3)
    for side in SIDES:
        s = SIDES[side]
        fist = (s * 0.17, -0.32, 0.06) - SHOULDER_IN_CHEST[side]
        hit = arm_target(side, np.pi / 2, -0.18, 1.0)
        block = (
            s * 0.05 if side == lead else s * 0.17,
            0.42 if side == lead else -0.32,
            0.22 if side == lead else 0.06,
        ) - SHOULDER_IN_CHEST[side]
        salute = (s * 0.04, -0.05, 0.3) - SHOULDER_IN_CHEST[side]
        e = ext[side][:, None]
        tgt = fist * (1 - e) + hit * e
        tgt = tgt * (1 - blk[:, None]) + np.asarray(block) * blk[:, None]
        blend_arm(seg, side, tgt, np.broadcast_to([s * 0.5, -1.0, -0.4], tgt.shape), chamber)
        blend_arm(
            seg,
            side,
            np.broadcast_to(salute, tgt.shape),
            np.broadcast_to([s * 0.8, -1.0, 0.0], tgt.shape),
            sal,
        )
        seg.spine[:, 2] += -s * 0.3 * ext[side]
    seg.neck[:, 1] -= 0.1 * sal
    return [seg]


def _kungfu_phrases(p):
    n, lead = p["punches"], p["lead"]
    return [
        "perform a kung fu routine",
        f"step {lead} into a horse stance and throw {count_word(n)} punches",
        "do a kung fu sequence of punches",
        "practice martial arts moves",
        f"take a wide stance to the {lead} and punch, then bow with fist in palm",
        "strike a kung fu pose and throw punches",
    ]


FAMILIES = [
    Family("jump_in_place", _jump_sample(False), _jump_make, _jump_phrases, "flight"),
    Family("jump_forward", _jump_sample(True), _jump_make, _jump_phrases, "flight"),
    Family("hop_one_foot", _hop_sample, _hop_make, _hop_phrases, "flight"),
    Family("jumping_jacks", _jacks_sample, _jacks_make, _jacks_phrases, "rate"),
    Family("spin", _spin_sample, _spin_make, _spin_phrases, "dur"),
    Family("backflip", _flip_sample, _flip_make, _flip_phrases, "flight"),
    Family("kung_fu", _kungfu_sample, _kungfu_make, _kungfu_phrases, "depth"),
]
