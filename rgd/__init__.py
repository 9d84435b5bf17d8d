"""rgd: language-driven whole-body control for the Unitree G1.

The package stays light at import: heavy modules (torch, mujoco) load where they are used.
"""

import os as _os

__version__ = "0.1.0"

# Headless offscreen rendering: MuJoCo picks its GL backend when it is first imported, so the
# choice is made here, before anything can import mujoco (sim/ and train/ import rgd first).
if not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")
