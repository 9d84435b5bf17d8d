"""The simulated G1: facts, MuJoCo model, ``G1Sim``, the LCM bridge and rendering."""

import rgd  # noqa: F401  (selects the headless GL backend before mujoco is imported)
