"""The simulated G1: facts, MuJoCo model, ``G1Sim``, the LCM bridge and rendering."""

import os as _os

# Headless offscreen rendering: MuJoCo picks its GL backend when it is first imported.
if not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")
