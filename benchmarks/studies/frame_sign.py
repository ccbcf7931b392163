"""How repeatable is the local keypoint frame between two scans of the same place?

The local frame (:func:`mvdesc.ops.frames.tangent_axes`, ``--frame local``) turns each keypoint's views
about its normal by the major tangent axis of the drawn points within ``--radius``, signed toward the
side with the larger sum of projections. A network that pools its views over the in-plane turn by 180°
(the default's two rotations) does not see that sign; a one-rotation network does. So the share of true
correspondences whose axes disagree in sign is the part of the matches a one-rotation network must
learn to be blind to by itself.

For pairs of simulated rooms (each fragment's ``cloud_bin_k.info.txt`` pose), points of fragment j
with a counterpart in fragment i (the nearest point within ``--match`` metres under the truth), drawn
as ``describe`` draws them (:func:`mvdesc.inference.views.view_input`, the 2.5 cm canonical sample):

* ``normal flipped``: the normals disagree (face away from each other);
* ``axis off``: the tangent axes differ by more than 30° even up to their sign;
* ``sign flipped``: among the others, the share whose axes point opposite ways, for the product's sign
  rule (``sum``) and three others computed on the same axes: ``count`` (the side most points lie on),
  ``weighted`` (projections weighted by ``radius - distance``), ``cube`` (the third moment).

    python -m benchmarks.studies.frame_sign --data /work/data/synth-v2 --scenes synth-s31-0000,...,synth-s31-0007 \\
        --pair-stride 6 --out /work/runs12/frame-sign.json

Prints the shares over all pairs and by overlap band (``gt_overlap.log``, where the scenes have one), naming
the CPU; writes them and every pair's as JSON.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.common import machine, print_table, write_json
from mvdesc.inference.views import view_input
from mvdesc.io import read_cloud
from mvdesc.ops.neighbours import NeighbourSearch, RadiusIndex
from mvdesc.threedmatch import read_gt_log, read_gt_overlap, read_info

RULES = ("sum", "count", "weighted", "cube")
AXIS_OFF_DEG = 30.0
OVERLAP_BANDS = ((0.0, 0.3), (0.3, 0.5), (0.5, 1.01))  # 3DLoMatch's band first


def signed_axes(points: np.ndarray, centres: np.ndarray, normals: np.ndarray, radius: float) -> dict[str, np.ndarray]:
    """Each rule's unit tangent axes (K, 3) at ``centres`` (K, 3) with unit ``normals``: the major axis of
    the offsets to ``points`` (N, 3) within ``radius``, projected on the tangent plane (the same axis
    for every rule; fewer than 3 neighbours: a zero row), signed by the rule."""
    search = NeighbourSearch(np.asarray(points, dtype=np.float64))
    out = {rule: np.zeros((len(centres), 3)) for rule in RULES}
    for k, near in enumerate(search.radius(np.asarray(centres, dtype=np.float64), radius)):
        q = search.points[near] - centres[k]
        q -= np.outer(q @ normals[k], normals[k])
        if len(q) < 3:
            continue
        axis = np.linalg.eigh(q.T @ q)[1][:, 2]
        p, d = q @ axis, np.linalg.norm(q, axis=1)
        scores = {"sum": p.sum(), "count": np.sign(p).sum(), "weighted": ((radius - d) * p).sum(), "cube": (p ** 3).sum()}
        for rule, score in scores.items():
            out[rule][k] = axis if score >= 0 else -axis
    return out


def pair_frames(cloud_i, cloud_j, truth: np.ndarray, rng: np.random.Generator, *, points: int, match: float,
                radius: float, voxel: float) -> dict:
    """One pair's counts: ``truth`` (4, 4) maps fragment j into fragment i; up to ``points`` seeded
    correspondences (a point of j whose nearest point of i under the truth is within ``match``)."""
    moved = cloud_j.points @ truth[:3, :3].T + truth[:3, 3]
    cand = rng.choice(len(moved), size=min(10 * points, len(moved)), replace=False)
    nearest, _ = RadiusIndex(np.asarray(cloud_i.points, dtype=np.float64)).nearest_index(moved[cand], match)
    keep = nearest >= 0
    kj, ki = cand[keep][:points], nearest[keep][:points]
    out = {"points": int(len(kj)), "normal flipped": 0, "axis off": 0, "judged": 0, **{rule: 0 for rule in RULES}}
    if not len(kj):
        return out
    vi = view_input(cloud_i, ki, voxel_size=voxel, radius=voxel, frame_radius=radius)
    vj = view_input(cloud_j, kj, voxel_size=voxel, radius=voxel, frame_radius=radius)
    rot = truth[:3, :3]
    ai = signed_axes(vi.points, vi.centres.astype(np.float64), vi.normals.astype(np.float64), radius)
    aj = signed_axes(vj.points, vj.centres.astype(np.float64), vj.normals.astype(np.float64), radius)
    aj = {rule: a @ rot.T for rule, a in aj.items()}
    same_normal = (vi.normals.astype(np.float64) * (vj.normals.astype(np.float64) @ rot.T)).sum(1) > 0
    aligned = np.abs((ai["sum"] * aj["sum"]).sum(1)) > np.cos(np.radians(AXIS_OFF_DEG))
    judged = same_normal & aligned
    out.update({"normal flipped": int((~same_normal).sum()), "axis off": int((same_normal & ~aligned).sum()),
                "judged": int(judged.sum())})
    for rule in RULES:
        out[rule] = int(((ai[rule] * aj[rule]).sum(1)[judged] < 0).sum())
    return out


def shares(rows: list[dict]) -> dict:
    """The pooled shares of :func:`pair_frames`' rows: normal flipped and axis off over all points, each
    rule's sign flips over the judged points."""
    n = sum(r["points"] for r in rows)
    judged = sum(r["judged"] for r in rows)
    out = {"pairs": len(rows), "points": n, "normal flipped": sum(r["normal flipped"] for r in rows) / max(n, 1),
           "axis off": sum(r["axis off"] for r in rows) / max(n, 1), "judged": judged}
    out.update({f"sign flipped ({rule})": sum(r[rule] for r in rows) / max(judged, 1) for rule in RULES})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="rooms in the 3DMatch layout with cloud_bin_k.info.txt poses and gt.log")
    ap.add_argument("--scenes", required=True, help="comma-separated scene names")
    ap.add_argument("--pair-stride", type=int, default=1, help="every k-th gt.log pair")
    ap.add_argument("--points", type=int, default=300, help="correspondences per pair")
    ap.add_argument("--match", type=float, default=0.01, help="metres: a correspondence's distance under the truth")
    ap.add_argument("--radius", type=float, default=0.3, help="metres: the frame's neighbourhood (the checkpoints' frame_radius)")
    ap.add_argument("--voxel", type=float, default=0.025, help="metres: the canonical sample (the checkpoints' voxel_size)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    for scene in args.scenes.split(","):
        folder = Path(args.data) / scene
        overlaps = read_gt_overlap(folder / "gt_overlap.log") if (folder / "gt_overlap.log").is_file() else {}
        pose = {}
        for i, j in sorted(read_gt_log(folder / "gt.log"))[::args.pair_stride]:
            for k in (i, j):
                pose.setdefault(k, read_info(folder / f"cloud_bin_{k}.info.txt")["base_pose"])
            truth = np.linalg.inv(pose[i]) @ pose[j]
            ci, cj = (read_cloud(folder / f"cloud_bin_{k}.ply") for k in (i, j))
            rows.append({"scene": scene, "i": i, "j": j, "overlap": overlaps.get((i, j)), **pair_frames(ci, cj, truth, rng, points=args.points,
                                                                       match=args.match, radius=args.radius, voxel=args.voxel)})
    summary = shares(rows)
    table = [{"overlap": "all", **summary}]
    for lo, hi in OVERLAP_BANDS:  # pairs without an overlap on record are in "all" only
        band = [r for r in rows if r["overlap"] is not None and lo <= r["overlap"] < hi]
        if band:
            table.append({"overlap": f"[{lo}, {min(hi, 1.0)})", **shares(band)})
    print_table([{k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()} for r in table], list(table[0]))
    print(machine())
    write_json(Path(args.out), {"config": vars(args), "summary": summary, "by_overlap": table[1:], "pairs": rows})


if __name__ == "__main__":
    main()
