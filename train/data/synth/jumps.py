"""Ballistic motions: jumps, hops, jumping jacks, the backflip.

A sequence of ground phases (each foot planted at a footprint, or held up) separated by
flights. In flight the pelvis moves at constant horizontal velocity and falls with g; on the
ground it dips and rises again, matching the flight's vertical speed at touchdown and take-off
(continuous in velocity), and travels between take-off and landing points chosen so the
horizontal speed is the same before and after each flight. Airborne feet keep their pose
relative to the pelvis, blended from take-off to landing, tucked up in between.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from train.data.synth.body import FLAT_PITCH, SHOULDER_IN_CHEST, SIDES, mv, rot_x, rot_y
from train.data.synth.motion import Foot, Seg, arms_neutral, frames, minjerk, stand_height
from train.data.synth.motion import neutral_toe as _neutral_toe

G = 9.81
TAKEOFF_RISE = 0.04  # m the pelvis is above standing height at take-off / touchdown (legs extended)


@dataclass
class Ground:
    """One ground phase: how long, where the pelvis is (x, z), the feet, how deep the dip."""

    duration: float
    center: tuple[float, float]
    prints: dict[str, np.ndarray | None]  # side -> toe on the ground, or None (foot held up)
    depth: float = 0.08  # m below take-off height at mid-stance
    yaw: float = 0.0
    held: dict[str, np.ndarray] = field(default_factory=dict)  # side -> toe rel. pelvis if held up


def stance_toe(
    side: str, x: float = 0.0, z: float = 0.0, width: float | None = None, yaw: float = 0.0
) -> np.ndarray:
    """A planted toe for a body standing at (x, z, yaw), feet ``width`` apart."""
    toe = _neutral_toe(side).copy()
    if width is not None:
        toe[0] += SIDES[side] * (width - 0.17) / 2
    return mv(rot_y(np.array(yaw)), toe) + [x, 0.0, z]


def _hermite(p0, m0, p1, m1, tau):
    t2, t3 = tau**2, tau**3
    return (
        (2 * t3 - 3 * t2 + 1) * p0
        + (t3 - 2 * t2 + tau) * m0
        + (-2 * t3 + 3 * t2) * p1
        + (t3 - t2) * m1
    )


def _vertical(grounds, flights, h_to, h_stand):
    """Pelvis height per phase: dip on the ground, parabola in the air."""
    out = []
    for i, gr in enumerate(grounds):
        n = frames(gr.duration)
        tau = np.arange(n) / n
        v_in = G * flights[i - 1] / 2 if i > 0 else 0.0
        v_out = G * flights[i] / 2 if i < len(flights) else 0.0
        start = h_to if i > 0 else h_stand
        end = h_to if i < len(flights) else h_stand
        depth = max(gr.depth, (v_in + v_out) * gr.duration / 12 + 0.01)
        low = min(start, end) - depth
        half = tau < 0.5
        h = np.where(
            half,
            _hermite(start, -v_in * gr.duration / 2, low, 0.0, np.clip(tau * 2, 0, 1)),
            _hermite(low, 0.0, end, v_out * gr.duration / 2, np.clip(tau * 2 - 1, 0, 1)),
        )
        out.append(h)
        if i < len(flights):
            m = frames(flights[i])
            tt = (np.arange(m) + 0.5) * flights[i] / m
            out.append(h_to + v_out * tt - G / 2 * tt**2)
    return np.concatenate(out)


def _horizontal(grounds, flights):
    """Pelvis x/z per phase with equal speed before and after each flight."""
    c = [np.array(g.center, dtype=float) for g in grounds]
    vel = []
    for i, f in enumerate(flights):
        span = f + grounds[i].duration / 4 + grounds[i + 1].duration / 4
        vel.append((c[i + 1] - c[i]) / span)
    out = []
    for i, gr in enumerate(grounds):
        n = frames(gr.duration)
        tau = (np.arange(n) / n)[:, None]
        v_in = vel[i - 1] if i > 0 else np.zeros(2)
        v_out = vel[i] if i < len(flights) else np.zeros(2)
        a = c[i] - v_in * gr.duration / 4
        b = c[i] + v_out * gr.duration / 4
        out.append(_hermite(a, v_in * gr.duration, b, v_out * gr.duration, tau))
        if i < len(flights):
            m = frames(flights[i])
            tt = ((np.arange(m) + 0.5) * flights[i] / m)[:, None]
            out.append(b + v_out * tt)
    return np.concatenate(out)


def ballistic(grounds: list[Ground], flights: list[float], tuck: float = 0.08) -> Seg:
    """Chain ground phases and flights into a segment (arms neutral; callers add their own)."""
    h_stand = stand_height()
    h_to = h_stand + TAKEOFF_RISE
    y = _vertical(grounds, flights, h_to, h_stand)
    xz = _horizontal(grounds, flights)
    n = len(y)
    root = np.stack([xz[:, 0], y, xz[:, 1]], -1)
    yaw = np.zeros(n)
    feet = {
        s: Foot(np.zeros((n, 3)), np.zeros(n), np.full(n, FLAT_PITCH[s]), np.zeros((n, 2), bool))
        for s in SIDES
    }
    free = np.zeros(n, dtype=bool)
    spans = []  # (kind, index, start, stop)
    k = 0
    for i, gr in enumerate(grounds):
        m = frames(gr.duration)
        spans.append(("g", i, k, k + m))
        k += m
        if i < len(flights):
            m = frames(flights[i])
            spans.append(("f", i, k, k + m))
            k += m
    for kind, i, a, b in spans:
        if kind == "g":
            _ground_feet(grounds[i], feet, root, a, b, landing=i > 0, takeoff=i < len(flights))
            yaw[a:b] = grounds[i].yaw
        else:
            free[a:b] = True
            yaw[a:b] = np.linspace(grounds[i].yaw, grounds[i + 1].yaw, b - a)
    for kind, _, a, b in spans:
        if kind == "f":
            _flight_feet(feet, root, yaw, a, b, tuck)
    z3 = np.zeros((n, 3))
    last = grounds[-1]
    seg = Seg(
        root,
        yaw,
        z3.copy(),
        z3.copy(),
        np.zeros((n, 2)),
        arms_neutral(n),
        feet,
        (last.center[0], last.center[1], last.yaw),
    )
    seg.free_height = free
    return seg


def _ground_feet(gr: Ground, feet, root, a, b, landing: bool, takeoff: bool) -> None:
    for side in SIDES:
        f = feet[side]
        toe = gr.prints.get(side)
        if toe is None:
            rel = gr.held.get(side, np.array([SIDES[side] * 0.09, -0.5, -0.28]))
            f.toe[a:b] = root[a:b] + mv(
                rot_y(np.full(b - a, gr.yaw)), np.broadcast_to(rel, (b - a, 3))
            )
            f.yaw[a:b] = gr.yaw
            f.pitch[a:b] = FLAT_PITCH[side] + 0.5
        else:
            f.toe[a:b] = toe
            f.yaw[a:b] = gr.yaw + SIDES[side] * 0.09
            f.planted[a:b] = True
            # the heel rises over the last third before take-off and comes down after landing
            n = b - a
            tau = np.arange(n) / max(n - 1, 1)
            rise = 0.45 * minjerk((tau - 0.7) / 0.3) if takeoff else 0.0
            settle = 0.3 * (1 - minjerk(tau / 0.2)) if landing else 0.0
            f.pitch[a:b] = FLAT_PITCH[side] + rise + settle


def _flight_feet(feet, root, yaw, a, b, tuck: float) -> None:
    n = b - a
    tau = (np.arange(n) + 0.5) / n
    s = minjerk(tau)[:, None]
    for side in SIDES:
        f = feet[side]
        r0 = rot_y(np.array(yaw[a - 1])).T @ (f.toe[a - 1] - root[a - 1])
        r1 = rot_y(np.array(yaw[min(b, len(yaw) - 1)])).T @ (
            f.toe[min(b, len(yaw) - 1)] - root[min(b, len(yaw) - 1)]
        )
        rel = r0 * (1 - s) + r1 * s
        rel[:, 1] += tuck * np.sin(np.pi * tau)
        f.toe[a:b] = root[a:b] + mv(rot_y(yaw[a:b]), rel)
        f.yaw[a:b] = yaw[a:b] + SIDES[side] * 0.09
        p0, p1 = f.pitch[a - 1], f.pitch[min(b, len(yaw) - 1)]
        f.pitch[a:b] = p0 * (1 - s[:, 0]) + p1 * s[:, 0] + 0.2 * np.sin(np.pi * tau)


def add_flip(seg: Seg, a: int, b: int, turns: float = -1.0) -> None:
    """Rotate the body about its left-right axis during the flight frames [a, b) (turns < 0:
    backward), tucking knees to the chest; the feet move with the pelvis frame, from their
    take-off pose to their landing pose."""
    n = b - a
    tau = (np.arange(n) + 0.5) / n
    ang = 2 * np.pi * turns * minjerk((tau - 0.08) / 0.84)
    tuck = np.sin(np.pi * np.clip((tau - 0.05) / 0.9, 0, 1)) ** 0.7
    seg.pelvis[a:b, 0] = ang
    seg.spine[a:b, 0] += 0.5 * tuck
    seg.neck[a:b, 1] += 0.3 * tuck
    prot = rot_y(seg.yaw[a:b]) @ rot_x(ang)
    s = minjerk(tau)[:, None]
    for side in SIDES:
        f = seg.feet[side]
        r0 = rot_y(np.array(seg.yaw[a - 1])).T @ (f.toe[a - 1] - seg.root[a - 1])
        r1 = rot_y(np.array(seg.yaw[b])).T @ (f.toe[b] - seg.root[b])
        tucked = np.array([SIDES[side] * 0.12, -0.3, 0.22])
        rel = (r0 * (1 - s) + r1 * s) * (1 - tuck[:, None]) + tucked * tuck[:, None]
        f.toe[a:b] = seg.root[a:b] + mv(prot, rel)
        f.pitch[a:b] = (f.pitch[a - 1] * (1 - s[:, 0]) + f.pitch[b] * s[:, 0]) + 0.4 * tuck - ang
        tgt = np.array([SIDES[side] * 0.14, -0.25, 0.3]) - SHOULDER_IN_CHEST[side]
        t0, p0 = seg.arms[side]
        t0 = t0.copy()
        w = tuck[:, None]
        t0[a:b] = t0[a:b] * (1 - w) + tgt * w
        seg.arms[side] = (t0, p0)
