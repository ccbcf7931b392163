"""The 3DMatch layout: the one place that knows its files (fusion, synth, training and
evaluation all read and write through it).

``ROOT/<scene>/cloud_bin_<k>.ply`` fragments (also ``.pcd``), ground truth beside them:

* ``gt.log``: blocks of a header ``i j n`` and a 4x4 matrix T with ``p_i = T p_j`` (T moves
  fragment j into fragment i's frame); ``gt.info``: the same headers, each with a 6x6
  information matrix; ``gt_overlap.log``: lines ``i,j,overlap``;
* ``cloud_bin_<k>.info.txt`` (what the benchmark's fusion script writes): a line
  ``<scene>\\t <sequence>\\t <first frame>\\t <last frame>\\t`` and the 4x4 base pose
  (camera-to-world of the fragment's first frame, so ``fragment -> world``) as 4 rows of ``%15.8e\\t``;
* ``cloud_bin_<k>.fusion.json`` (mvdesc's sidecar, written last: a fragment is finished only
  when it is there);
* optional keypoint files ``cloud_bin_<k>.keypoints.txt`` (one 0-based index per line),
  ``cloud_bin_<k>.keypts.npy`` or ``cloud_bin_<k>.keypoints.npy``.

ROOT may also be a single scene folder. Ground truth missing beside the fragments is looked up
in ``gt_root/<scene>/`` (e.g. ``shared/data/3dmatch/benchmarks/3DMatch``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .io.atomic import write_bytes
from .io.ply import ply_bytes

FRAGMENT_RE = re.compile(r"^cloud_bin_(\d+)\.(ply|pcd)$")
KEYPOINT_NAMES = ("cloud_bin_{k}.keypoints.txt", "cloud_bin_{k}.keypts.npy", "cloud_bin_{k}.keypoints.npy")

# ---------------------------------------------------------------------------- ground-truth files


def _read_blocks(path: str | Path, rows: int) -> dict[tuple[int, int], np.ndarray]:
    lines = [ln.split() for ln in Path(path).read_text().splitlines() if ln.strip()]
    out: dict[tuple[int, int], np.ndarray] = {}
    step = rows + 1
    if len(lines) % step:
        raise ValueError(f"{path}: expected blocks of 1 header + {rows} rows, got {len(lines)} lines")
    for k in range(0, len(lines), step):
        head = lines[k]
        if len(head) < 2:
            raise ValueError(f"{path}: bad header line {' '.join(head)!r}")
        i, j = int(head[0]), int(head[1])
        mat = np.array([[float(v) for v in row] for row in lines[k + 1:k + step]], dtype=np.float64)
        if mat.shape != (rows, rows):
            raise ValueError(f"{path}: block for ({i}, {j}) is not {rows}x{rows}")
        out[(i, j)] = mat
    return out


def read_gt_log(path: str | Path) -> dict[tuple[int, int], np.ndarray]:
    """``{(i, j): T}`` with ``p_i = T p_j``."""
    return _read_blocks(path, 4)


def read_gt_info(path: str | Path) -> dict[tuple[int, int], np.ndarray]:
    """``{(i, j): 6x6 information matrix}``."""
    return _read_blocks(path, 6)


def _write_blocks(path: str | Path, blocks: dict[tuple[int, int], np.ndarray], num_fragments: int) -> None:
    with open(path, "w") as f:
        for (i, j), mat in sorted(blocks.items()):
            f.write(f"{i}\t{j}\t{num_fragments}\n")
            for row in np.asarray(mat, dtype=np.float64):
                f.write("\t".join(f"{v:.10e}" for v in row) + "\n")


def write_gt_log(path: str | Path, transforms: dict[tuple[int, int], np.ndarray], num_fragments: int) -> None:
    """Write ``{(i, j): T}`` in the ``gt.log`` layout."""
    _write_blocks(path, transforms, num_fragments)


def write_gt_info(path: str | Path, infos: dict[tuple[int, int], np.ndarray], num_fragments: int) -> None:
    """Write ``{(i, j): 6x6}`` in the ``gt.info`` layout."""
    _write_blocks(path, infos, num_fragments)


def read_gt_overlap(path: str | Path) -> dict[tuple[int, int], float]:
    """``{(i, j): overlap}`` from ``gt_overlap.log`` (``i,j,overlap`` per line)."""
    out = {}
    for line in Path(path).read_text().splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) >= 3:
            out[(int(parts[0]), int(parts[1]))] = float(parts[2])
    return out


# ---------------------------------------------------------------------------- fragment files

def info_text(scene: str, sequence: str, first_frame: int, last_frame: int, base_pose) -> str:
    """``cloud_bin_k.info.txt`` as the benchmark's fusion script writes it: a line
    ``scene\\t sequence\\t first\\t last\\t`` and the 4x4 base pose (camera-to-world of the first
    frame) as 4 rows of ``%15.8e\\t``."""
    pose = np.asarray(base_pose, dtype=np.float64).reshape(4, 4)
    lines = [f"{scene}\t {sequence}\t {int(first_frame)}\t {int(last_frame)}\t"]
    lines += ["\t ".join(f"{v:15.8e}" for v in row) + "\t" for row in pose]
    return "\n".join(lines) + "\n"


def read_info(path: str | Path) -> dict:
    """Parse a ``cloud_bin_k.info.txt``: ``scene``, ``sequence``, ``first_frame``, ``last_frame``
    and ``base_pose`` (4x4 fragment-to-world)."""
    lines = [ln.split() for ln in Path(path).read_text().splitlines() if ln.strip()]
    if len(lines) < 5 or len(lines[0]) < 4:
        raise InputError("info_unreadable", f"{path}: expected a header 'scene sequence first last' and 4 pose rows")
    try:
        pose = np.array([[float(v) for v in row[:4]] for row in lines[1:5]], dtype=np.float64)
        info = {"scene": lines[0][0], "sequence": lines[0][1], "first_frame": int(lines[0][2]),
                "last_frame": int(lines[0][3]), "base_pose": pose}
    except ValueError as exc:
        raise InputError("info_unreadable", f"{path}: {exc}") from None
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)) or not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-6):
        raise InputError("info_unreadable", f"{path}: the base pose must be 4 finite rows of 4 numbers ending in 0 0 0 1")
    return info


def write_fragment(out_dir: str | Path, index: int, points: np.ndarray, *, scene: str, sequence: str,
                   first_frame: int, last_frame: int, base_pose, sidecar: dict | None = None) -> Path:
    """Write ``cloud_bin_<index>.ply`` (points (P, 3) metres, base frame) and
    ``cloud_bin_<index>.info.txt``, each atomically, then the ``cloud_bin_<index>.fusion.json``
    sidecar (``sidecar`` plus the point count) that marks the fragment finished. Returns the PLY path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ply = out / f"cloud_bin_{index}.ply"
    meta_path = out / f"cloud_bin_{index}.fusion.json"
    if meta_path.exists():
        meta_path.unlink()  # rewriting: the fragment is unfinished until the new sidecar lands
    write_bytes(ply, ply_bytes(points))
    write_bytes(out / f"cloud_bin_{index}.info.txt",
                info_text(scene, sequence, first_frame, last_frame, base_pose).encode("ascii"))
    meta = dict(sidecar or {})
    meta["points"] = int(len(points))
    write_bytes(meta_path, (json.dumps(meta, indent=2) + "\n").encode("utf-8"))
    return ply


def parse_fragments(text: str) -> list[int]:
    """Fragment numbers from ``'4,5'``, ``'0-5'`` or ``'0-3,7'`` (ranges inclusive), in the
    order given, repeats kept. ``ValueError`` for anything else."""
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.strip().partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


# ---------------------------------------------------------------------------- finding fragments and scenes

@dataclass
class Scene:
    """A scene folder of the layout: its fragments ``{k: path}``, ground truth ``{(i, j): T}`` with
    ``p_i = T p_j``, gt.info matrices, and where the ground truth came from."""

    name: str
    folder: Path
    fragments: dict[int, Path]
    gt: dict[tuple[int, int], np.ndarray]
    info: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    gt_source: str = ""

    def pairs(self) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
        """(pairs with both fragments present, pairs skipped for a missing fragment)."""
        ok, skipped = [], []
        for i, j in sorted(self.gt):
            (ok if i in self.fragments and j in self.fragments else skipped).append((i, j))
        return ok, skipped


def fragments_in(folder: Path) -> dict[int, Path]:
    """``{k: path}`` of the ``cloud_bin_<k>.ply`` / ``.pcd`` fragments in ``folder``."""
    out = {}
    for p in sorted(folder.iterdir()):
        m = FRAGMENT_RE.match(p.name)
        if m and p.is_file():
            out[int(m.group(1))] = p
    return out


def find_scenes(root: str | Path, gt_root: str | Path | None = None, only: list[str] | None = None) -> list[Scene]:
    """Scenes under ``root`` that have fragments and ground truth (``gt.log``)."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such folder")
    folders = [root] if fragments_in(root) else sorted(p for p in root.iterdir() if p.is_dir())
    scenes = []
    for folder in folders:
        if only and folder.name not in only:
            continue
        frags = fragments_in(folder)
        if not frags:
            continue
        candidates = [folder] + ([Path(gt_root) / folder.name] if gt_root else [])
        gt_dir = next((d for d in candidates if (d / "gt.log").is_file()), None)
        if gt_dir is None:
            raise FileNotFoundError(f"{folder}: no gt.log beside the fragments"
                                    + (f" nor in {Path(gt_root) / folder.name}" if gt_root else " (give --gt-root)"))
        info = read_gt_info(gt_dir / "gt.info") if (gt_dir / "gt.info").is_file() else {}
        scenes.append(Scene(folder.name, folder, frags, read_gt_log(gt_dir / "gt.log"), info, str(gt_dir)))
    if not scenes:
        raise FileNotFoundError(f"{root}: no scene with cloud_bin_<k>.ply fragments")
    return scenes


def keypoint_file(fragment: Path) -> Path | None:
    """The fragment's own keypoint file (:data:`KEYPOINT_NAMES`, first found), or None."""
    k = FRAGMENT_RE.match(fragment.name).group(1)
    for name in KEYPOINT_NAMES:
        p = fragment.parent / name.format(k=k)
        if p.is_file():
            return p
    return None


def load_scene(folder: Path) -> Scene:
    """One scene folder as training reads it: a :class:`Scene` whose ``gt`` holds the pairs with both fragments present and ``gt_source`` says where they came
    from: ``"gt.log"`` or ``"info.txt"`` (every pair i < j of the base poses)."""
    frags = fragments_in(folder)
    if (folder / "gt.log").is_file():
        try:
            gt = read_gt_log(folder / "gt.log")
        except ValueError as exc:
            raise InputError("gt_malformed", str(exc)) from None
        truth = {p: t for p, t in gt.items() if p[0] in frags and p[1] in frags}
        return Scene(folder.name, folder, frags, truth, gt_source="gt.log")
    infos = {k: folder / f"cloud_bin_{k}.info.txt" for k in frags}
    missing = [k for k, p in infos.items() if not p.is_file()]
    if missing:
        raise InputError("no_ground_truth", f"{folder}: no gt.log and no cloud_bin_<k>.info.txt for fragments {missing[:5]}")
    poses = {k: read_info(p)["base_pose"] for k, p in infos.items()}
    keys = sorted(frags)
    truth = {(i, j): np.linalg.inv(poses[i]) @ poses[j] for a, i in enumerate(keys) for j in keys[a + 1:]}
    return Scene(folder.name, folder, frags, truth, gt_source="info.txt")


def discover_scenes(root: str | Path) -> list[Scene]:
    """Every scene under ``root`` (or ``root`` itself when it holds fragments)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError("data_not_found", f"{root}: no such folder")
    folders = [root] if fragments_in(root) else sorted(p for p in root.iterdir() if p.is_dir())
    scenes = [load_scene(f) for f in folders if fragments_in(f)]
    if not scenes:
        raise InputError("data_empty", f"{root}: no scene folder with cloud_bin_<k>.ply fragments")
    return scenes
