"""Offline training: data, retargeting, environments, PPO, DAgger, generator training."""

import rgd  # noqa: F401  (selects the headless GL backend before mujoco is imported)
