"""Validation on held-out pairs with the evaluation protocol's metrics.

For each validation pair ``(i, j)`` (``p_i = T p_j``): ``val_keypoints`` random keypoints per
fragment (seeded, the same at every validation), descriptors through the one inference path
(:func:`mvdesc.inference.describe`), mutual matches, inlier ratio at tau1 = 0.10 m, and
feature-match recall at tau2 = 0.05 / 0.2 over the pairs (:mod:`mvdesc.protocol`);
plus RANSAC registration on the keypoints (success: rotation < 15 deg, translation < 0.3 m).
"""

from __future__ import annotations

import numpy as np

from .. import protocol as M
from ..inference import describe
from ..network import MVDescModel
from ..ops.keypoints import sample_keypoints
from ..pointcloud import PointCloud
from ..registration import RansacOptions, mutual_matches, register
from .config import TrainConfig
from .pairs import FragmentStore, PairRecord, TrainingData


def choose_val_pairs(pairs: list[PairRecord], count: int, seed: int) -> list[PairRecord]:
    """A fixed, seeded subset of at most ``count`` validation pairs, in name order."""
    if len(pairs) <= count:
        return list(pairs)
    pick = np.random.default_rng([seed, 13]).choice(len(pairs), size=count, replace=False)
    return [pairs[k] for k in sorted(pick)]


def validate(model: MVDescModel, data: TrainingData, store: FragmentStore, pairs: list[PairRecord],
             cfg: TrainConfig, device) -> dict:
    """Feature-match recall, inlier ratio and registration success over ``pairs``."""
    ratios, successes, correct, matches = [], [], [], []
    radius = cfg.radius or None
    for n, rec in enumerate(pairs):
        fi = store.get(rec.scene, data.fragment_path(rec.scene, rec.i))
        fj = store.get(rec.scene, data.fragment_path(rec.scene, rec.j))
        kp_i = sample_keypoints(len(fi.points), cfg.val_keypoints, seed=cfg.seed * 100_003 + 2 * n)
        kp_j = sample_keypoints(len(fj.points), cfg.val_keypoints, seed=cfg.seed * 100_003 + 2 * n + 1)
        kw = dict(radius=radius, device=device, precision=cfg.precision, backend=cfg.backend, progress=False)
        d_i = describe(PointCloud(fi.points, fi.normals), kp_i, model, **kw)
        d_j = describe(PointCloud(fj.points, fj.normals), kp_j, model, **kw)
        src, tgt = fj.points[kp_j].astype(np.float64), fi.points[kp_i].astype(np.float64)
        m = mutual_matches(d_j, d_i)  # source = j, target = i
        inl = M.match_inliers(src, tgt, m, rec.transform)
        # the protocol's registration (RANSAC on mutual matches), so validation stays comparable across runs
        opts = RansacOptions(max_iterations=cfg.val_ransac_iterations, seed=0, estimator="ransac", candidates="mutual")
        reg = register(src, tgt, d_j, d_i, opts, rule=None)
        ok, _, _ = M.registration_success(reg.transformation, rec.transform, None)
        ratios.append(M.inlier_ratio(inl))
        successes.append(bool(ok))
        correct.append(int(inl.sum()))
        matches.append(int(len(m)))
    if not pairs:
        return {}
    return {
        "val_pairs": len(pairs),
        "val_fmr_0.05": M.feature_match_recall(ratios, 0.05),
        "val_fmr_0.2": M.feature_match_recall(ratios, 0.2),
        "val_inlier_ratio": float(np.mean(ratios)),
        "val_registration": float(np.mean(successes)),
        "val_correct": float(np.mean(correct)),
        "val_matches": float(np.mean(matches)),
    }
