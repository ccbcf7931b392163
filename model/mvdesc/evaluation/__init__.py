"""Evaluation on the 3DMatch protocol (and ETH / custom data in the same layout)."""

from ..threedmatch import Scene, find_scenes
from .config import EvalConfig
from .layout import PROFILES, Profile
from .methods import FPFHDescriber, MVDescDescriber, lmvcnn_describer
from .runner import NoEvaluablePairs, evaluate
from .variants import Variant

__all__ = ["EvalConfig", "FPFHDescriber", "MVDescDescriber", "NoEvaluablePairs", "PROFILES", "Profile", "Scene",
           "Variant", "evaluate", "find_scenes", "lmvcnn_describer"]
