"""Stepping gaits: walking (any direction, curving), running, marching, turning in place.

The root follows a path (speed along a direction relative to the heading, heading changing at
a rate); feet alternate swing and stance on a fixed schedule. Each stance plants the foot at
the path point of its mid-stance, offset sideways, and it stays exactly there until it lifts
(its heel may rise: a toe-off). Walking bobs the pelvis like an inverted pendulum; running's
pelvis is ballistic in flight (g = 9.81 m/s^2) and dips in stance, continuous in velocity.
Arms, pelvis and spine counter-swing with the legs, read off where the feet actually are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from sim.human_skeleton import FPS
from train.data.synth.body import ANKLE_HEIGHT, FLAT_PITCH, LEG, SIDES, foot_vector
from train.data.synth.motion import (
    ANKLE_Z,
    STANCE_WIDTH,
    TOE_OUT,
    Foot,
    Seg,
    arm_target,
    arms_neutral,
    body_frame,
    frames,
    minjerk,
    ramp,
    stand_height,
)

G = 9.81
OTHER = {"left": "right", "right": "left"}


@dataclass(frozen=True)
class Gait:
    duration: float  # s, including standing before and after
    speed: float = 1.2  # m/s of the pelvis along ``direction``
    direction: float = 0.0  # rad from the heading: 0 forward, pi back, +pi/2 to the left
    turn: float = 0.0  # rad of heading change over the clip (+: to the left)
    cycle: float = 1.1  # s per gait cycle (two steps)
    duty: float = 0.6  # fraction of a cycle each foot is in stance (< 0.5: running)
    swing_height: float = 0.08  # m toe clearance at mid-swing
    width: float = STANCE_WIDTH  # m between the feet, sideways
    lead: str = "right"  # the foot that steps first
    rest: float = 0.5  # s standing still at each end
    accel: float = 0.8  # s to reach full speed (and to stop)
    bob: float = 0.02  # m pelvis rise at mid-stance (walking)
    lean: float = 0.03  # rad forward trunk lean at full speed
    arm_swing: float = 0.35  # rad of arm swing each way
    arm_reach: float = 0.93  # arm extension (0.6: bent like a runner)
    arm_raise: float = 0.0  # rad the arms are held forward (runners hold them up)
    crouch: float = 0.0  # m the pelvis is lower while moving


# --------------------------------------------------------------------------- schedule


def _schedule(g: Gait, n: int) -> tuple[list[tuple[str, float, float]], float, float]:
    """Swings (foot, start, end) in time order, the moving interval's start and end."""
    t0, t1 = g.rest, g.duration - g.rest
    span = t1 - t0
    steps = max(2, int(round((span - (1 - g.duty) * g.cycle) / (g.cycle / 2))) + 1)
    cycle = span / ((steps - 1) / 2 + (1 - g.duty))
    swing = (1 - g.duty) * cycle
    out = []
    for i in range(steps):
        foot = g.lead if i % 2 == 0 else OTHER[g.lead]
        a = t0 + i * cycle / 2
        out.append((foot, a, a + swing))
    return out, t0, t1


def _path(
    g: Gait, t: np.ndarray, t0: float, t1: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Speed profile u (0..1), heading and pelvis x/z along the path."""
    acc = min(g.accel, (t1 - t0) / 2.5)
    u = ramp(t, t0, t0 + acc) * (1 - ramp(t, t1 - acc, t1))
    w = u / max(u.sum() / FPS, 1e-9)
    yaw = np.concatenate([[0.0], np.cumsum((g.turn * w)[:-1]) / FPS])
    fwd, left = body_frame(yaw + g.direction)
    vel = g.speed * u[:, None] * fwd
    pos = np.concatenate([[np.zeros(3)], np.cumsum(vel[:-1], axis=0) / FPS])
    return u, yaw, pos


def footprint(side: str, center: np.ndarray, yaw: float, width: float) -> tuple[np.ndarray, float]:
    """Toe position (on the ground) and foot yaw for a foot planted beside ``center``."""
    fwd, left = body_frame(np.array(yaw))
    fyaw = yaw + SIDES[side] * TOE_OUT
    ankle = center * [1, 0, 1] + SIDES[side] * width / 2 * left + ANKLE_Z * fwd
    toe = ankle + foot_vector(side, np.array(fyaw), np.array(FLAT_PITCH[side]))
    toe[1] = 0.0
    return toe, fyaw


def _foot_track(g, side, swings, t, pos, yaw) -> Foot:
    """Stance plants at mid-stance path points; swings arc between footprints."""
    n = len(t)
    mine = [(a, b) for f, a, b in swings if f == side]
    stances = [(0.0, mine[0][0])] + [(mine[i][1], mine[i + 1][0]) for i in range(len(mine) - 1)]
    stances.append((mine[-1][1], t[-1] + 1.0 / FPS))
    prints = []
    for k, (a, b) in enumerate(stances):
        i = (
            0
            if k == 0
            else (
                n - 1 if k == len(stances) - 1 else int(np.clip(round((a + b) / 2 * FPS), 0, n - 1))
            )
        )
        width = STANCE_WIDTH if k in (0, len(stances) - 1) else g.width
        prints.append(footprint(side, pos[i], float(yaw[i]), width))
    toe = np.zeros((n, 3))
    fyaw = np.zeros(n)
    pitch = np.full(n, FLAT_PITCH[side])
    planted = np.zeros((n, 2), dtype=bool)
    for k, (a, b) in enumerate(stances):
        m = (t >= a - 1e-9) & (t < b - 1e-9)
        toe[m], fyaw[m], planted[m] = prints[k][0], prints[k][1], True
    for k, (a, b) in enumerate(mine):
        m = (t >= a - 1e-9) & (t < b - 1e-9)
        tau = (t[m] - a) / (b - a)
        s = (0.35 * tau + 0.65 * minjerk(tau))[:, None]  # leaves the ground already moving
        (p0, y0), (p1, y1) = prints[k], prints[k + 1]
        toe[m] = p0 * (1 - s) + p1 * s
        toe[m, 1] = g.swing_height * np.sin(np.pi * tau)
        fyaw[m] = y0 * (1 - s[:, 0]) + y1 * s[:, 0]
        pitch[m] = (
            FLAT_PITCH[side]
            + 0.25 * np.sin(np.pi * tau) * (1 - tau)
            - 0.12 * np.sin(np.pi * tau) * tau
        )
    return Foot(toe, fyaw, pitch, planted)


# --------------------------------------------------------------------------- pelvis and upper body


def _height(g: Gait, t, u, feet) -> np.ndarray:
    h_stand = stand_height()
    both = feet["left"].planted[:, 1] & feet["right"].planted[:, 1]
    none = ~(feet["left"].planted[:, 1] | feet["right"].planted[:, 1])
    if g.duty >= 0.5:  # walking: highest in single support, lowest in double support
        single = (~both).astype(float)
        pend = gaussian_filter1d(single, 0.08 * FPS) * 2 - 1
        return h_stand - g.crouch * u + g.bob * u * pend
    stance_t = g.duty * g.cycle
    flight_t = max(g.cycle / 2 - stance_t, 1e-3)
    dx = g.speed * stance_t / 2 + 0.05
    reach = min(0.96 * LEG[s] for s in SIDES)
    h_td = ANKLE_HEIGHT + np.sqrt(max(reach**2 - dx**2, 0.3)) + 0.08 - g.crouch
    c_stance = -G * flight_t / (2 * stance_t)
    h = np.full(len(t), h_td)
    # piecewise parabolas over runs of stance / flight frames (continuous in velocity)
    state = np.where(none, 1, 0)
    edges = np.flatnonzero(np.diff(state)) + 1
    bounds = np.concatenate([[0], edges, [len(t)]])
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        ta, tb = (a - 0.5) / FPS, (b - 0.5) / FPS
        c = G / 2 if state[a] == 1 else c_stance
        h[a:b] = h_td + c * (t[a:b] - ta) * (tb - t[a:b])
    return h_stand * (1 - u) + h * u


def _stride(feet, yaw, pos, stride: float) -> np.ndarray:
    """+1 when the left foot is furthest ahead of the right, -1 the other way."""
    fwd, _ = body_frame(yaw)
    d = ((feet["left"].toe - feet["right"].toe) * fwd).sum(-1)
    return np.clip(gaussian_filter1d(d, 2.0) / max(stride / 2, 0.05), -1.5, 1.5)


def _arms(g: Gait, sigma: np.ndarray, u: np.ndarray, n: int):
    arms = arms_neutral(n)
    for side in SIDES:
        sgn = -1.0 if side == "left" else 1.0  # left arm goes back when the left leg is ahead
        theta = (g.arm_raise + sgn * g.arm_swing * sigma) * u
        reach = g.arm_reach * u + 0.95 * (1 - u) - 0.06 * np.clip(theta, 0, None)
        elev = np.abs(theta) + 0.14 * (1 - u) + 0.08 * u
        azim = np.where(theta >= 0, 0.25, np.pi - 0.25) * u + 1.25 * (1 - u)
        tgt = arm_target(side, elev, azim, reach)
        blend = u[:, None]
        arms[side] = (arms[side][0] * (1 - blend) + tgt * blend, arms[side][1])
    return arms


def locomote(g: Gait) -> Seg:
    """One stepping segment: stand, move along the path, stop and stand."""
    n = frames(g.duration)
    t = np.arange(n) / FPS
    swings, t0, t1 = _schedule(g, n)
    u, yaw, pos = _path(g, t, t0, t1)
    feet = {s: _foot_track(g, s, swings, t, pos, yaw) for s in SIDES}
    root = pos.copy()
    # sway the pelvis over the supporting foot
    _, left = body_frame(yaw)
    sup = sum(SIDES[s] * feet[s].planted[:, 1] for s in SIDES)
    sway = gaussian_filter1d(sup.astype(float), 0.1 * FPS) * min(g.width, 0.3) * 0.22 * u
    root += sway[:, None] * left
    root[:, 1] = _height(g, t, u, feet)
    sigma = _stride(feet, yaw, pos, g.speed * g.cycle / 2 + 0.1)
    pelvis = np.zeros((n, 3))
    pelvis[:, 0] = g.lean * 0.4 * u
    pelvis[:, 1] = -0.03 * sway / 0.05 * 0.5
    pelvis[:, 2] = -0.12 * sigma * u
    spine = np.zeros((n, 3))
    spine[:, 0] = g.lean * 0.6 * u
    spine[:, 2] = 0.2 * sigma * u
    neck = np.zeros((n, 2))
    neck[:, 0] = -0.5 * spine[:, 2] - pelvis[:, 2]
    neck[:, 1] = -0.6 * g.lean * u
    end = (float(pos[-1, 0]), float(pos[-1, 2]), float(yaw[-1]))
    return Seg(root, yaw, pelvis, spine, neck, _arms(g, sigma, u, n), feet, end)
