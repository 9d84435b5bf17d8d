"""rgd: language-driven whole-body control for the Unitree G1.

The package stays light at import: heavy modules (torch, mujoco) load where they are used.
"""

__version__ = "0.1.0"
