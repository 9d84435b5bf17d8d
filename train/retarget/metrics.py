"""Quality measures of retargeted motions: foot sliding and key-body error."""

from __future__ import annotations

import numpy as np

from sim.g1_facts import KEY_BODIES
from sim.g1_motion import G1Motion
from sim.retarget.model import ANKLES

FOOT_KEYS = tuple(KEY_BODIES.index(a) for a in ANKLES)


def foot_sliding(m: G1Motion) -> float:
    """Mean horizontal travel of a planted foot between consecutive contact frames (cm per
    contact frame); 0 when no foot is ever planted twice in a row."""
    d, n = 0.0, 0
    for k, kb in enumerate(FOOT_KEYS):
        both = m.foot_contact[1:, k] & m.foot_contact[:-1, k]
        step = np.linalg.norm(np.diff(m.keybody_pos[:, kb, :2], axis=0), axis=-1)
        d += float(step[both].sum())
        n += int(both.sum())
    return 100.0 * d / max(n, 1)
