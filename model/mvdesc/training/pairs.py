"""Training data: fragment pairs of 3DMatch-layout scenes and matching point pairs in them.

A scene folder holds ``cloud_bin_<k>.ply`` fragments and ground truth, either ``gt.log``
(``p_i = T p_j``, used when present) or one ``cloud_bin_<k>.info.txt`` per fragment whose
last four rows are its base pose ``P_k`` (fragment -> world; as ``mvdesc fuse``/``mvdesc synth``
and the 3DMatch fusion tool write them), so that ``T_ij = P_i^-1 P_j`` for every pair i < j.

* Overlap of a pair (where ``gt_overlap.log`` lacks it): both fragments voxel-downsampled
  (``overlap_voxel``); the share of fragment j's points with a point of fragment i within
  ``overlap_tolerance`` under T, and the same the other way; the larger of the two (the
  overlap seen from the smaller fragment). Pairs with overlap >= ``min_overlap`` are kept.
* Matching candidates of a pair: one point of fragment j per ``overlap_voxel`` voxel, moved by
  T, matched to its nearest neighbour in the full fragment i when closer than
  ``match_tolerance``; at most ``max_candidates`` (seeded); rows ``(index in i, index in j)``.
* A step's point pairs: ``point_pairs`` candidates drawn with a seeded generator, greedily
  kept at least ``min_separation`` apart in fragment i (so no negative is a near-duplicate of
  its anchor's positive).

Overlaps and candidates are cached per scene under the cache folder, keyed by every setting
and by the fragment files' sizes and modification times; normals are cached per fragment.
Validation scenes (never trained on) are chosen by name or as a seeded share of the scenes.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError
from ..io import read_cloud
from ..io.atomic import save_npy, save_npz
from ..log import log
from ..ops.normals import estimate_normals
from ..threedmatch import Scene, discover_scenes, read_gt_overlap
from .config import TrainConfig

CACHE_VERSION = 1



# ---------------------------------------------------------------------------- scenes

def split_scenes(names: list[str], cfg: TrainConfig) -> tuple[list[str], list[str]]:
    """(training scenes, validation scenes): ``cfg.val_scenes`` by name, else a seeded
    ``val_fraction`` of the scenes (at least one when the share is positive and there are two
    or more scenes)."""
    names = sorted(names)
    if cfg.val_scenes:
        unknown = sorted(set(cfg.val_scenes) - set(names))
        if unknown:
            raise InputError("bad_config", f"val_scenes {unknown} are not in the data (scenes: {names[:10]}...)")
        val = sorted(cfg.val_scenes)
    elif cfg.val_fraction > 0 and len(names) >= 2:
        count = min(len(names) - 1, max(1, round(cfg.val_fraction * len(names))))
        order = np.random.default_rng([cfg.seed, 7]).permutation(len(names))
        val = sorted(names[i] for i in order[:count])
    else:
        val = []
    train = [n for n in names if n not in val]
    if not train:
        raise InputError("bad_config", "every scene is a validation scene: nothing left to train on")
    return train, val


# ---------------------------------------------------------------------------- geometry

def transform_points(points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 3) points moved by a 4x4 rigid transform, float64."""
    p = np.asarray(points, dtype=np.float64)
    return p @ t[:3, :3].T + t[:3, 3]


def voxel_representatives(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied voxel (the first in index order), sorted. (M,)"""
    keys = np.floor(np.asarray(points, dtype=np.float64) / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def pair_overlap(points_i: np.ndarray, points_j: np.ndarray, t: np.ndarray, tolerance: float) -> float:
    """Overlap of fragments i and j (downsampled (N, 3) clouds) under ``p_i = T p_j``: the
    larger of the shares of j's points near i and of i's points near j."""
    if len(points_i) == 0 or len(points_j) == 0:
        return 0.0
    moved = transform_points(points_j, t)
    lo, hi = np.maximum(moved.min(0), points_i.min(0)), np.minimum(moved.max(0), points_i.max(0))
    if np.any(lo - hi > tolerance):  # bounding boxes apart: no overlap
        return 0.0
    d_j, _ = cKDTree(points_i).query(moved, k=1, distance_upper_bound=tolerance)
    d_i, _ = cKDTree(moved).query(points_i, k=1, distance_upper_bound=tolerance)
    return float(max(np.mean(d_j < tolerance), np.mean(d_i < tolerance)))


def match_candidates(tree_i: cKDTree, points_j: np.ndarray, t: np.ndarray, voxel: float, tolerance: float,
                     max_count: int, rng: np.random.Generator) -> np.ndarray:
    """Matching point pairs (C, 2) int32 rows ``(index in i, index in j)``: one point of j per
    voxel whose nearest neighbour in i (``tree_i``, the full fragment) under T is closer than
    ``tolerance``; at most ``max_count``, drawn with ``rng``, sorted."""
    reps = voxel_representatives(points_j, voxel)
    dist, nn = tree_i.query(transform_points(points_j[reps], t), k=1, distance_upper_bound=tolerance)
    ok = dist < tolerance
    rows = np.stack((nn[ok], reps[ok]), axis=1).astype(np.int32)
    if len(rows) > max_count:
        rows = rows[np.sort(rng.choice(len(rows), size=max_count, replace=False))]
    return rows


def sample_point_pairs(candidates: np.ndarray, points_i: np.ndarray, count: int, min_separation: float,
                       rng: np.random.Generator) -> np.ndarray:
    """``count`` rows of ``candidates`` (C, 2), in a random order, greedily at least
    ``min_separation`` apart in fragment i (topped up, closest-allowed first, when too few
    are). -> (count, 2) int64."""
    if len(candidates) < count:
        raise ValueError(f"need {count} candidates, have {len(candidates)}")
    order = rng.permutation(len(candidates))
    chosen: list[int] = []
    xyz = np.zeros((count, 3))
    sep2 = min_separation * min_separation
    for c in order:
        p = points_i[candidates[c, 0]]
        if chosen and np.min(((xyz[:len(chosen)] - p) ** 2).sum(1)) < sep2:
            continue
        xyz[len(chosen)] = p
        chosen.append(int(c))
        if len(chosen) == count:
            break
    if len(chosen) < count:
        rest = np.setdiff1d(order, chosen, assume_unique=True)
        rest = rest[np.argsort(rng.random(len(rest)))]
        chosen += [int(c) for c in rest[:count - len(chosen)]]
    return candidates[np.asarray(chosen)].astype(np.int64)


# ---------------------------------------------------------------------------- fragments

@dataclass
class Fragment:
    """A training fragment: points (N, 3) float32 metres and unit normals (N, 3) float32
    facing the sensor, or None where the model estimates them on its canonical sample
    (:func:`mvdesc.inference.view_input`)."""

    points: np.ndarray
    normals: np.ndarray | None


def file_signature(path: Path) -> str:
    st = path.stat()
    return f"{path.name}:{st.st_size}:{st.st_mtime_ns}"


class FragmentStore:
    """Loads fragments and keeps the last few. ``whole_normals``: give every point a normal
    (the file's, else estimated once with ``knn`` neighbours and cached on disk), as a model
    drawing the cloud as given (no canonical sampling) needs; otherwise only the file's
    normals are kept."""

    def __init__(self, cache_dir: Path, knn: int = 30, whole_normals: bool = True, keep: int = 16):
        self.cache_dir = Path(cache_dir)
        self.knn = knn
        self.whole_normals = whole_normals
        self.keep = keep
        self._recent: OrderedDict[str, Fragment] = OrderedDict()

    def get(self, scene: str, path: Path) -> Fragment:
        key = str(path)
        if key in self._recent:
            self._recent.move_to_end(key)
            return self._recent[key]
        cloud = read_cloud(path)
        normals = cloud.normals
        if normals is None and self.whole_normals:
            digest = hashlib.sha256(f"{file_signature(path)}:{self.knn}".encode()).hexdigest()[:16]
            cache = self.cache_dir / scene / f"{path.stem}.normals-{digest}.npy"
            if cache.is_file():
                normals = np.load(cache, allow_pickle=False)
            else:
                normals = estimate_normals(cloud.points, self.knn)
                cache.parent.mkdir(parents=True, exist_ok=True)
                save_npy(cache, normals)  # processes may race: each writes its own temporary file
        frag = Fragment(cloud.points.astype(np.float32), None if normals is None else normals.astype(np.float32))
        self._recent[key] = frag
        while len(self._recent) > self.keep:
            self._recent.popitem(last=False)
        return frag


# ---------------------------------------------------------------------------- pairs

@dataclass
class PairRecord:
    """One fragment pair: ``p_i = transform p_j``; ``candidates`` (C, 2) rows (index in i, index in j)."""

    scene: str
    i: int
    j: int
    transform: np.ndarray
    overlap: float
    candidates: np.ndarray

    @property
    def name(self) -> str:
        return f"{self.scene}/{self.i}-{self.j}"


def _settings_key(scene: Scene, cfg: TrainConfig) -> str:
    parts = {
        "version": CACHE_VERSION, "seed": cfg.seed, "voxel": cfg.overlap_voxel, "overlap_tol": cfg.overlap_tolerance,
        "match_tol": cfg.match_tolerance, "max_candidates": cfg.max_candidates, "truth": scene.gt_source,
        "files": [file_signature(scene.fragments[k]) for k in sorted(scene.fragments)],
        "pairs": [[i, j, np.round(t, 9).tolist()] for (i, j), t in sorted(scene.gt.items())],
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def scene_pairs(scene: Scene, cfg: TrainConfig, cache_dir: Path) -> list[PairRecord]:
    """Every ground-truth pair of ``scene`` with its overlap and matching candidates (cached).
    Pairs below ``min_overlap`` or with fewer than ``point_pairs`` candidates are left out."""
    key = _settings_key(scene, cfg)
    cache = Path(cache_dir) / scene.name / f"pairs-{key}.npz"
    if cache.is_file():
        z = np.load(cache, allow_pickle=False)
        index = json.loads(str(z["index"]))
        records = [PairRecord(scene.name, r["i"], r["j"], np.array(r["transform"]), r["overlap"], z[f"c{r['i']}_{r['j']}"])
                   for r in index]
    else:
        records = _compute_scene_pairs(scene, cfg)
        cache.parent.mkdir(parents=True, exist_ok=True)
        index = [{"i": r.i, "j": r.j, "transform": r.transform.tolist(), "overlap": r.overlap} for r in records]
        save_npz(cache, index=np.array(json.dumps(index)), **{f"c{r.i}_{r.j}": r.candidates for r in records})
    return [r for r in records if r.overlap >= cfg.min_overlap and len(r.candidates) >= cfg.point_pairs]


def _compute_scene_pairs(scene: Scene, cfg: TrainConfig) -> list[PairRecord]:
    overlap_log = scene.folder / "gt_overlap.log"
    overlaps = read_gt_overlap(overlap_log) if overlap_log.is_file() else {}
    clouds = {k: read_cloud(p).points for k, p in scene.fragments.items()}
    small = {k: pts[voxel_representatives(pts, cfg.overlap_voxel)] for k, pts in clouds.items()}
    rng = np.random.default_rng([cfg.seed, 11])
    records = []
    trees: dict[int, cKDTree] = {}
    for (i, j), t in sorted(scene.gt.items()):
        ov = overlaps.get((i, j))
        if ov is None:
            ov = pair_overlap(small[i], small[j], t, cfg.overlap_tolerance)
        if ov < cfg.min_overlap:
            records.append(PairRecord(scene.name, i, j, t, float(ov), np.zeros((0, 2), np.int32)))
            continue
        if i not in trees:
            trees = {i: cKDTree(clouds[i])}  # pairs are sorted by i: one tree at a time
        cands = match_candidates(trees[i], clouds[j], t, cfg.overlap_voxel, cfg.match_tolerance, cfg.max_candidates, rng)
        records.append(PairRecord(scene.name, i, j, t, float(ov), cands))
    kept = sum(r.overlap >= cfg.min_overlap for r in records)
    log(f"{scene.name}: {len(scene.fragments)} fragments, {len(records)} pairs ({scene.gt_source}), "
        f"{kept} with overlap >= {cfg.min_overlap:g}")
    return records


@dataclass
class TrainingData:
    """Training and validation pairs of a data folder."""

    root: Path
    scenes: dict[str, Scene]
    train: list[PairRecord]
    val: list[PairRecord]
    train_scenes: list[str]
    val_scenes: list[str]

    def fragment_path(self, scene: str, k: int) -> Path:
        return self.scenes[scene].fragments[k]

    def summary(self) -> dict:
        return {
            "root": str(self.root), "train_scenes": self.train_scenes, "val_scenes": self.val_scenes,
            "train_pairs": len(self.train), "val_pairs": len(self.val),
            "train_fragments": sum(len(self.scenes[s].fragments) for s in self.train_scenes),
            "digest": self.digest(),
        }

    def digest(self) -> str:
        """Identifies the training pairs (names and candidates): a resumed run checks it."""
        h = hashlib.sha256()
        for r in self.train:
            h.update(r.name.encode())
            h.update(np.ascontiguousarray(r.candidates).tobytes())
        return h.hexdigest()[:16]


def load_training_data(root: str | Path, cfg: TrainConfig, cache_dir: str | Path) -> TrainingData:
    scenes = {s.name: s for s in discover_scenes(root)}
    train_names, val_names = split_scenes(list(scenes), cfg)
    pairs = {name: scene_pairs(scenes[name], cfg, Path(cache_dir)) for name in sorted(scenes)}
    train = [r for n in train_names for r in pairs[n]]
    val = [r for n in val_names for r in pairs[n]]
    if not train:
        raise InputError("data_no_pairs", f"{root}: no training pair with overlap >= {cfg.min_overlap:g} and at least "
                                          f"{cfg.point_pairs} matching points (scenes: {train_names[:10]})")
    return TrainingData(Path(root), scenes, train, val, train_names, val_names)
