"""Simulated training data: generated indoor rooms scanned by a simulated Kinect along
hand-held trajectories, fused by :mod:`mvdesc.fusion` into fragments in the 3DMatch layout.

``generate(OUT, SynthConfig(scenes=N, seed=S))`` is what ``mvdesc synth OUT --scenes N --seed S``
runs. The renderer and the network never import this package.
"""

from .fragments import SynthConfig, generate, pair_overlaps, scene_name
from .scenes import Room, generate_room
from .sensor import DepthCamera, render_depth
from .trajectories import hand_held

__all__ = ["DepthCamera", "Room", "SynthConfig", "generate", "generate_room", "hand_held", "pair_overlaps",
           "render_depth", "scene_name"]
