"""Per-tick timings of the control loop, in preallocated arrays (no allocation per tick)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIELDS = (
    "t",
    "late",
    "mode",
    "read",
    "obs",
    "infer",
    "publish",
    "total",
    "generating",
    "state_age",
)


class TickLog:
    """A ring of the last ``capacity`` ticks; seconds unless noted."""

    def __init__(self, capacity: int = 200_000):
        self.capacity = capacity
        self.data = np.zeros((capacity, len(FIELDS)), dtype=np.float64)
        self.n = 0
        self.missed = 0

    def add(self, now: float, late: float, ctrl, generating: bool, total: float) -> None:
        st = ctrl.last_state
        age = now - st.rx_time if st is not None else np.nan
        tm = ctrl.timing
        self.data[self.n % self.capacity] = (
            now,
            late,
            int(ctrl.mode),
            tm.read,
            tm.obs,
            tm.infer,
            tm.publish,
            total,
            float(generating),
            age,
        )
        self.n += 1

    def rows(self) -> np.ndarray:
        if self.n <= self.capacity:
            return self.data[: self.n]
        i = self.n % self.capacity
        return np.concatenate([self.data[i:], self.data[:i]])

    def column(self, name: str, last: int | None = None) -> np.ndarray:
        r = self.rows()
        if last is not None:
            r = r[-last:]
        return r[:, FIELDS.index(name)]

    def jitter_p99_ms(self, last: int = 500) -> float:
        late = self.column("late", last)
        return float(np.percentile(late, 99) * 1e3) if late.size else 0.0

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        np.savez_compressed(p, fields=np.array(FIELDS), ticks=self.rows(), missed=self.missed)
        return p


def load_ticks(path: str | Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        fields = [str(f) for f in z["fields"]]
        ticks = z["ticks"]
    return {f: ticks[:, i] for i, f in enumerate(fields)}


def miss_tolerance_s(ticks: dict[str, np.ndarray]) -> float:
    """The lateness beyond which a wake-up counts as a missed deadline: half the loop's
    period (``rgd.timing.Pacer``), the period read from the tick times."""
    t = ticks["t"]
    return 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else float("inf")
