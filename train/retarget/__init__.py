"""Human (HumanML3D 22 joints) -> Unitree G1 retargeting and the stability filter.

``retarget(joints, fps=20, setting="fast"|"phc", cfg) -> G1Motion`` is the public entry
point (``train.retarget.api``); ``check_stability`` (``train.retarget.stability``) is the
motion filter. Submodules load lazily, so importing the configs stays cheap for the CLI.
"""

from __future__ import annotations

from typing import Any

__all__ = ["retarget", "check_stability", "RetargetConfig", "StabilityConfig"]


def __getattr__(name: str) -> Any:
    if name == "retarget":
        from train.retarget.api import retarget

        return retarget
    if name == "check_stability":
        from train.retarget.stability import check_stability

        return check_stability
    if name in ("RetargetConfig", "StabilityConfig"):
        from train.retarget import config

        return getattr(config, name)
    raise AttributeError(name)
