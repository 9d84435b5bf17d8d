"""Balance of retargeted steps: the pelvis over the stance foot, as the G1 needs.

Scaling (``scaling.scale_to_g1``) keeps the human's pelvis path times the leg ratio (~0.76)
but sets the feet at the G1's own hip width, so a human's weight shift shrinks against a
wider stance. In single support the G1's centre of mass then stays ~0.1 m beside its stance
sole, and the reference is not balanced: its zero-moment point (linear inverted pendulum,
``p = c - c''/w^2``) lies outside the sole, and a tracking policy can only keep both feet
down. ``balance_steps`` moves the pelvis over the ground (the trunk and arms with it, the knees
half as far, the feet not at all) onto the pendulum's bounded solution for a ZMP that
follows the stance foot: ``c = k * p`` with ``k(tau) = w/2 exp(-w |tau|)``, which looks
ahead, so the weight shifts before a foot lifts, and the body speeds up and slows down over
each step as a pendulum does.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim.retarget.scaling import Targets

G = 9.81
RAMP_S = 0.4  # before the first and after the last single support: ZMP between the feet


def single_supports(contact: np.ndarray) -> np.ndarray:
    return np.flatnonzero(contact.sum(axis=1) == 1)


def step_window(contact: np.ndarray, fps: float) -> np.ndarray:
    """(T,) 1 from the first to the last single-support frame, falling linearly to 0 over
    ``RAMP_S`` on either side: where the balance shift applies (a bow or a squat in the same
    clip keeps its own pelvis). Needs a single support (``zmp_reference`` not None)."""
    single, t = single_supports(contact), np.arange(len(contact))
    ramp = max(1.0, RAMP_S * fps)
    gap = np.maximum(single[0] - t, t - single[-1])
    return np.clip(1.0 - gap / ramp, 0.0, 1.0)


def zmp_reference(ankle_xy: np.ndarray, contact: np.ndarray, fps: float) -> np.ndarray | None:
    """(T,2) where the ZMP should be: on the stance ankle in single support, moving linearly
    from one stance to the next in between, from (to) the feet's midpoint over ``RAMP_S``
    before the first (after the last) single support; None without two single supports."""
    t = len(contact)
    single = single_supports(contact)
    if len(single) < 2:
        return None
    stance = ankle_xy[single, np.argmax(contact[single], axis=1)]
    mid = ankle_xy.mean(axis=1)
    ramp = max(1, round(RAMP_S * fps))
    a, b = max(0, single[0] - ramp), min(t - 1, single[-1] + ramp)
    knots = np.concatenate([[a], single, [b]])
    vals = np.concatenate([mid[a : a + 1], stance, mid[b : b + 1]])
    frames = np.arange(t)
    p = np.stack([np.interp(frames, knots, vals[:, d]) for d in range(2)], axis=1)
    outside = (frames < a) | (frames > b)
    p[outside] = mid[outside]
    return p


def lipm_com(p: np.ndarray, fps: float, omega: float) -> np.ndarray:
    """(T,2) the bounded CoM of ``c'' = omega^2 (c - p)``: ``p`` smoothed by the pendulum's
    two-sided exponential kernel (edges held)."""
    half = int(np.ceil(5.0 * fps / omega))
    k = np.exp(-omega * np.abs(np.arange(-half, half + 1)) / fps)
    k /= k.sum()
    padded = np.pad(p, ((half, half), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, d], k, mode="valid") for d in range(2)], axis=1)


def capped(shift: np.ndarray, max_shift: float) -> tuple[np.ndarray, float]:
    """(shift with its length cut to ``max_shift``, share of frames cut)."""
    n = np.linalg.norm(shift, axis=1)
    over = n > max_shift
    scale = np.where(over, max_shift / np.maximum(n, 1e-12), 1.0)
    return shift * scale[:, None], float(over.mean())


def balance_steps(tg: Targets, max_shift: float) -> Targets:
    """``tg`` with the pelvis moved onto the balanced path (see the module) around its
    steps, by at most ``max_shift`` [m]; a clip without single support (standing, both-feet
    jumps) is returned as it is."""
    p = zmp_reference(tg.ankle[..., :2], tg.contact, tg.fps)
    if p is None:
        return tg
    omega = float(np.sqrt(G / max(float(np.mean(tg.pelvis_pos[:, 2])), 0.3)))
    c = lipm_com(p, tg.fps, omega)
    shift = np.zeros((tg.num_frames, 3))
    shift[:, :2], cut = capped(
        (c - tg.pelvis_pos[:, :2]) * step_window(tg.contact, tg.fps)[:, None], max_shift
    )
    body = shift[:, None]
    return replace(
        tg,
        pelvis_pos=tg.pelvis_pos + shift, hip=tg.hip + body, knee=tg.knee + 0.5 * body,
        shoulder=tg.shoulder + body, elbow=tg.elbow + body, hand=tg.hand + body,
        scale={
            **tg.scale, "balance_shift_max": float(np.linalg.norm(shift, axis=1).max()),
            "balance_capped_share": cut,
        },
    )  # fmt: skip
