"""An evaluation run's settings (:class:`EvalConfig`) and how results.json records them."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from . import metrics as M
from .variants import Variant


@dataclass
class EvalConfig:
    benchmark: str = "custom"
    keypoints: int | None = None  # first N of a keypoint file, or N sampled (default 5000)
    variant: Variant = field(default_factory=Variant)
    ransac_iterations: int = 50_000
    ransac_seed: int = 0
    # the registration's estimator and candidates (mvdesc.registration.RansacOptions); the
    # 3DMatch protocol's: RANSAC on mutual matches
    estimator: str = "ransac"
    candidates: str = "mutual"
    keypoint_seed: int = 0
    tau1: float = M.TAU1
    gt_root: str | None = None
    scenes: list[str] | None = None
    # sample-size curve: also evaluate the first n keypoints of each fragment for every n here
    # (descriptors are computed once, for all keypoints, and sliced)
    sample_sizes: list[int] | None = None
    cache_dir: str | None = None  # descriptor cache root (default: the output folder); share it between runs
    fragments: list[int] | None = None  # only these fragment numbers (default: all present)
    # pair evaluations (matching, RANSAC) in this many worker processes; every RANSAC call is
    # seeded and single-threaded, so the results do not depend on it
    jobs: int = 1

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ValueError("jobs must be at least 1")


def config_dict(cfg: EvalConfig) -> dict:
    """The run's settings and protocol as ``results.json`` records them."""
    d = asdict(cfg)
    d["variant"] = cfg.variant.key
    d["tau2"] = list(M.TAU2)
    d["fmr_rule"] = "inlier ratio > tau2 (strict), mutual nearest neighbours"
    d["registration"] = ("RANSAC on mutual matches of the keypoints (distance 0.05 m, ransac_n 3, confidence 0.999); "
                         "recall over non-consecutive pairs with gt.info: eps <= 0.04; without gt.info: "
                         "rotation < 15 deg and translation < 0.3 m")
    return d
