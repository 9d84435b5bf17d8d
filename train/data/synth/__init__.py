"""rgd-synth: a built-in, text-annotated human motion library on HumanML3D's skeleton.

``build_library(out_dir, SynthConfig(...))`` writes it in HumanML3D layout; ``FAMILIES`` lists
the motion families (name -> ``Family``).
"""

from train.data.synth.config import SynthConfig
from train.data.synth.families import FAMILIES
from train.data.synth.library import BuildReport, build_library

__all__ = ["FAMILIES", "BuildReport", "SynthConfig", "build_library"]
