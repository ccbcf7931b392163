"""One pair's evaluation as a picklable job (worker processes run :func:`evaluate_pair`):
mutual matches, their inliers under the ground truth, and the registration.

Registration uses the one registration path (:func:`mvdesc.registration.register`; the
protocol's RANSAC on mutual matches unless the run asks for another estimator or candidates)
with source = fragment j, target = fragment i.
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from ..registration import RansacOptions, mutual_matches, register
from ..threedmatch import Scene
from . import metrics as M
from .cache import FragmentResult
from .config import EvalConfig


@dataclass(frozen=True)
class PairJob:
    """Everything one pair's evaluation needs (picklable, for the worker processes): the
    ground truth ``truth`` (4, 4) maps fragment ``j`` into fragment ``i``; ``info`` (6, 6) is its
    gt.info matrix or None."""

    scene: str
    i: int
    j: int
    truth: np.ndarray
    info: np.ndarray | None
    fi: FragmentResult
    fj: FragmentResult
    tau1: float
    ransac_iterations: int
    ransac_seed: int
    estimator: str = "ransac"
    candidates: str = "mutual"


def make_job(scene: Scene, i: int, j: int, fi: FragmentResult, fj: FragmentResult, cfg: EvalConfig) -> PairJob:
    """The job of pair ``(i, j)`` of ``scene`` with its fragments' described keypoints."""
    return PairJob(scene.name, i, j, scene.gt[(i, j)], scene.info.get((i, j)), fi, fj, cfg.tau1,
                   cfg.ransac_iterations, cfg.ransac_seed, cfg.estimator, cfg.candidates)


def evaluate_pair(job: PairJob) -> dict:
    """Matches, inliers and registration of one pair (source = fragment j, target = i)."""
    fi, fj, truth = job.fi, job.fj, job.truth
    # the same transform between the variant frames: T' = R_i T R_j^-1
    truth_v = fi.rotation @ truth @ np.linalg.inv(fj.rotation)
    matches = mutual_matches(fj.descriptors, fi.descriptors)  # source = j, target = i
    inl = M.match_inliers(fj.coords, fi.coords, matches, truth_v, job.tau1)
    opts = RansacOptions(max_iterations=job.ransac_iterations, seed=job.ransac_seed, estimator=job.estimator,
                         candidates=job.candidates)
    # the protocol's path: the estimator alone on the keypoints, judged by its error (no ICP, no success
    # rule); a failed registration (fewer than 4 inliers: the identity) counts as a failure
    reg = register(fj.coords, fi.coords, fj.descriptors, fi.descriptors, opts, rule=None)
    estimate = np.linalg.inv(fi.rotation) @ reg.transformation @ fj.rotation  # back to the original frames
    ok, rule, value = M.registration_success(estimate, truth, job.info)
    return {
        "scene": job.scene, "i": job.i, "j": job.j, "matches": int(len(matches)), "correct": int(inl.sum()),
        "inlier_ratio": M.inlier_ratio(inl), "registration_pair": M.is_registration_pair(job.i, job.j),
        "success": bool(ok), "success_rule": rule, "error_value": value,
        "registration_ok": bool(reg.success), "registration_reason": reg.reason,
        "rotation_error_deg": M.rotation_error_deg(estimate, truth),
        "translation_error_m": M.translation_error(estimate, truth), "estimate": estimate.tolist(),
    }


def run_pairs(jobs: list[PairJob], pool: Executor | None) -> list[dict]:
    """:func:`evaluate_pair` of every job, in order (in ``pool``'s workers when given)."""
    if pool is None or len(jobs) < 2:
        return [evaluate_pair(job) for job in jobs]
    return list(pool.map(evaluate_pair, jobs))
