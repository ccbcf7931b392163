"""The pose graph of a reconstruction: initial poses from a spanning tree of the successful
registrations, Open3D's global optimisation (Levenberg–Marquardt with its line process, which
prunes loop closures that disagree with the rest), and which edges it kept.

Conventions: an edge ``(i, j, T)`` has ``p_i = T p_j`` (T moves fragment j into fragment i's
frame, as a registration of source j onto target i returns it); a node pose ``P_k`` moves
fragment k into fragment 0's frame, so ``P_j = P_i T``. Open3D's ``PoseGraphEdge(s, t, T)``
has ``p_t = T p_s``: the edge is added with ``s = j``, ``t = i``.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .._open3d import open3d


@dataclass
class Edge:
    """One constraint: fragment ``j`` into fragment ``i``'s frame by ``pose`` (4, 4) float64,
    its 6x6 ``information``, ``odometry`` (trusted: never pruned) or a loop closure, the
    registration's ``confidence`` and ``inliers`` (the spanning tree's order), and ``planted``
    (an extra edge given by the caller: in the graph, never in the spanning tree)."""

    i: int
    j: int
    pose: np.ndarray
    information: np.ndarray
    odometry: bool = False
    confidence: float = 0.0
    inliers: int = 0
    planted: bool = False


@dataclass
class GraphResult:
    """The optimised poses of the placed fragments ({k: (4, 4)}, fragment k into fragment 0),
    the fragments left unplaced with why (``not_connected``: no chain of successful
    registrations reaches fragment 0; ``pruned``: the optimisation pruned the edges that did),
    for each edge (by position in the input) whether the optimisation ``kept`` it (None: not in
    the graph), whether it was in the spanning tree, the initial poses, and the alternative
    starts tried (:func:`optimise`: fragment, edge, the fragments it moved, the evidence before
    and with it, whether it was kept)."""

    poses: dict[int, np.ndarray]
    unplaced: dict[int, str]
    kept: list[bool | None]
    in_tree: list[bool]
    initial: dict[int, np.ndarray] = field(default_factory=dict)
    alternatives: list[dict] = field(default_factory=list)


# A pruned edge whose implied pose of a fragment is further than this from the optimised one
# (degrees, metres) names an alternative start; the search tries at most MAX_ALTERNATIVES.
CONFLICT_DEG = 15.0
CONFLICT_M = 0.30
MAX_ALTERNATIVES = 16

Evidence = Callable[[int, dict[int, np.ndarray]], float]
"""The cost of fragment ``k`` at ``poses[k]`` against the other placed fragments (lower is
better; e.g. how much of the scene it puts where another sensor saw empty space)."""


def spanning_tree(n: int, edges: list[Edge], via: dict[int, int] | None = None) -> tuple[dict[int, np.ndarray], list[bool]]:
    """Initial poses of the fragments reachable from fragment 0 (fragment 0 at the identity)
    through the non-planted edges, grown from fragment 0 taking odometry edges first, then the
    most confident (then most inliers, then lowest indices) edge reaching a new fragment.
    ``via`` {fragment: edge position}: that fragment is reached through that edge only (left
    out when the edge's other end is reached through it alone). Returns the poses and, per
    edge, whether it is in the tree."""
    via = via or {}
    adj: dict[int, list[int]] = {k: [] for k in range(n)}
    for e, edge in enumerate(edges):
        if not edge.planted:
            adj[edge.i].append(e)
            adj[edge.j].append(e)

    def rank(e: int) -> tuple:
        ed = edges[e]
        return (not ed.odometry, -ed.confidence, -ed.inliers, min(ed.i, ed.j), max(ed.i, ed.j), e)

    poses = {0: np.eye(4)}
    in_tree = [False] * len(edges)
    heap = [(rank(e), e, 0) for e in adj[0]]
    heapq.heapify(heap)
    while heap:
        _, e, frm = heapq.heappop(heap)
        ed = edges[e]
        to = ed.j if frm == ed.i else ed.i
        if to in poses or via.get(to, e) != e:
            continue
        poses[to] = poses[frm] @ ed.pose if to == ed.j else poses[frm] @ np.linalg.inv(ed.pose)
        in_tree[e] = True
        for e2 in adj[to]:
            other = edges[e2].j if edges[e2].i == to else edges[e2].i
            if other not in poses:
                heapq.heappush(heap, (rank(e2), e2, to))
    return poses, in_tree


def optimise(n: int, edges: list[Edge], max_correspondence_distance: float, edge_prune_threshold: float = 0.25,
             preference_loop_closure: float = 1.0, evidence: Evidence | None = None,
             max_alternatives: int = MAX_ALTERNATIVES) -> GraphResult:
    """Place the fragments: initial poses from :func:`spanning_tree`, then Open3D's
    ``global_optimization`` (Levenberg–Marquardt, the line process over the loop closures with
    ``edge_prune_threshold``, ``reference_node`` 0) over every edge between placed fragments.
    A fragment whose every path to fragment 0 went through pruned edges is unplaced.

    With ``evidence``, the start is checked: the greedy tree can reach a fragment first through
    a wrong edge (a symmetry of the scene) that the optimisation then keeps while it prunes the
    right one, and wrong edges can agree with each other, so the graph alone cannot tell. Each
    pruned edge implying a pose of one of its fragments more than ``CONFLICT_DEG`` /
    ``CONFLICT_M`` from the optimised one (one per group of such edges agreeing with each
    other, best ranked first, at most ``max_alternatives`` in all) is tried as that fragment's
    way into the tree; the solution replaces the current one when it places as many fragments
    and the summed ``evidence`` of the fragments whose poses differ between the two is lower.
    Each try is recorded in ``alternatives``. The caller limits Open3D's threads for
    reproducible sums."""
    best = _solve(n, edges, {}, max_correspondence_distance, edge_prune_threshold, preference_loop_closure)
    if evidence is None or max_alternatives <= 0:
        return best
    best_via: dict[int, int] = {}
    tries: list[dict] = []
    for k, e in _alternative_starts(edges, best)[:max_alternatives]:
        implied = _implied(edges[e], k, best.poses)
        if implied is None or _differs(implied, best.poses[k]):
            via = {**best_via, k: e}
            cand = _solve(n, edges, via, max_correspondence_distance, edge_prune_threshold, preference_loop_closure)
            moved = sorted(m for m in best.poses if m in cand.poses and _differs(best.poses[m], cand.poses[m]))
            cost_best = float(sum(evidence(m, best.poses) for m in moved))
            cost_cand = float(sum(evidence(m, cand.poses) for m in moved))
            better = len(cand.poses) >= len(best.poses) and bool(moved) and cost_cand < cost_best
            tries.append({"fragment": k, "edge": [edges[e].i, edges[e].j], "moved": moved, "cost": round(cost_best, 6),
                          "alternative_cost": round(cost_cand, 6), "placed": len(cand.poses), "chosen": better})
            if better:
                best, best_via = cand, via
    best.alternatives = tries
    return best


def _solve(n: int, edges: list[Edge], via: dict[int, int], max_correspondence_distance: float, edge_prune_threshold: float,
           preference_loop_closure: float) -> GraphResult:
    """One optimisation from the spanning tree with ``via`` (see :func:`optimise`)."""
    o3d = open3d()
    reg = o3d.pipelines.registration
    initial, in_tree = spanning_tree(n, edges, via)
    placed = sorted(initial)
    node_of = {k: m for m, k in enumerate(placed)}
    graph = reg.PoseGraph()
    for k in placed:
        graph.nodes.append(reg.PoseGraphNode(initial[k]))
    used: list[int] = []
    for e, ed in enumerate(edges):
        if ed.i in node_of and ed.j in node_of:
            graph.edges.append(reg.PoseGraphEdge(node_of[ed.j], node_of[ed.i], ed.pose, ed.information,
                                                 uncertain=not ed.odometry))
            used.append(e)
    kept: list[bool | None] = [None] * len(edges)
    if len(placed) > 1 and used:
        option = reg.GlobalOptimizationOption(max_correspondence_distance=max_correspondence_distance,
                                              edge_prune_threshold=edge_prune_threshold,
                                              preference_loop_closure=preference_loop_closure, reference_node=0)
        reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(),
                                reg.GlobalOptimizationConvergenceCriteria(), option)
        kept = _kept_edges(edges, used, graph, node_of)
    ref_inv = np.linalg.inv(np.asarray(graph.nodes[0].pose, dtype=np.float64))  # fragment 0 exactly at the identity
    poses = {k: np.eye(4) if k == 0 else ref_inv @ np.asarray(graph.nodes[node_of[k]].pose, dtype=np.float64) for k in placed}
    unplaced = {k: "not_connected" for k in range(n) if k not in node_of}
    reach = _reachable(n, [edges[e] for e in range(len(edges)) if kept[e]])
    for k in placed:
        if k not in reach:
            unplaced[k] = "pruned"
            del poses[k]
    return GraphResult(poses, dict(sorted(unplaced.items())), kept, in_tree, initial)


def _kept_edges(edges: list[Edge], used: list[int], graph, node_of: dict[int, int]) -> list[bool | None]:
    """Per edge: in the optimised graph (True), pruned (False), not in the graph (None). The
    optimisation keeps the surviving edges in their order, so they are matched in order by
    their nodes and transformation."""
    kept: list[bool | None] = [None] * len(edges)
    survivors = [(g.source_node_id, g.target_node_id, np.asarray(g.transformation)) for g in graph.edges]
    s = 0
    for e in used:
        ed = edges[e]
        hit = (s < len(survivors) and survivors[s][0] == node_of[ed.j] and survivors[s][1] == node_of[ed.i]
               and np.array_equal(survivors[s][2], ed.pose))
        kept[e] = bool(hit)
        s += int(hit)
    return kept


def _alternative_starts(edges: list[Edge], result: GraphResult) -> list[tuple[int, int]]:
    """(fragment, edge position) pairs to try as starts: per placed fragment but fragment 0, its
    pruned non-planted edges to placed fragments implying its pose more than CONFLICT_DEG /
    CONFLICT_M from the optimised one, one per group of such edges implying the same pose (the
    best ranked). Ordered by the fragment's support first (fewest kept edges, then fewest
    inliers on them: the pose resting on the least evidence is doubted first), then by the
    edge's rank (confidence, inliers, then indices)."""
    support = {k: [0, 0] for k in result.poses}
    for e, ed in enumerate(edges):
        if result.kept[e]:
            for k in (ed.i, ed.j):
                if k in support:
                    support[k][0] += 1
                    support[k][1] += ed.inliers
    out: list[tuple[tuple, int, int]] = []
    for k in sorted(result.poses):
        if k == 0:
            continue
        groups: list[np.ndarray] = []
        cands = [e for e, ed in enumerate(edges) if result.kept[e] is False and not ed.planted and k in (ed.i, ed.j)
                 and (ed.j if ed.i == k else ed.i) in result.poses]
        cands.sort(key=lambda e: (-edges[e].confidence, -edges[e].inliers, edges[e].i, edges[e].j, e))
        for e in cands:
            implied = _implied(edges[e], k, result.poses)
            if not _differs(implied, result.poses[k]) or any(not _differs(implied, g) for g in groups):
                continue
            groups.append(implied)
            out.append(((*support[k], -edges[e].confidence, -edges[e].inliers, edges[e].i, edges[e].j, k), k, e))
    return [(k, e) for _, k, e in sorted(out)]


def _implied(ed: Edge, k: int, poses: dict[int, np.ndarray]) -> np.ndarray | None:
    """Fragment ``k``'s pose implied by edge ``ed`` and its other end's pose (None: not placed)."""
    other = ed.j if ed.i == k else ed.i
    if other not in poses:
        return None
    return poses[other] @ np.linalg.inv(ed.pose) if k == ed.i else poses[other] @ ed.pose


def _differs(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether poses ``a`` and ``b`` (4, 4) differ by more than CONFLICT_DEG or CONFLICT_M."""
    d = np.linalg.inv(a) @ b
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    return bool(angle > CONFLICT_DEG or np.linalg.norm(d[:3, 3]) > CONFLICT_M)


def _reachable(n: int, edges: list[Edge]) -> set[int]:
    adj: dict[int, set[int]] = {k: set() for k in range(n)}
    for ed in edges:
        adj[ed.i].add(ed.j)
        adj[ed.j].add(ed.i)
    seen, todo = {0}, [0]
    while todo:
        for m in adj[todo.pop()]:
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


def information(source_points: np.ndarray, target_points: np.ndarray, pose: np.ndarray, distance: float) -> np.ndarray:
    """Open3D's 6x6 information matrix of an edge: ``get_information_matrix_from_point_clouds``
    of the source's and target's canonical samples (N, 3) under ``pose`` (source into target)
    at ``distance`` metres."""
    from .._open3d import point_cloud

    o3d = open3d()
    return np.asarray(o3d.pipelines.registration.get_information_matrix_from_point_clouds(
        point_cloud(source_points), point_cloud(target_points), distance, np.asarray(pose, dtype=np.float64)))


def free_space_evidence(sample: Callable[[int], np.ndarray], sensor_origin=(0.0, 0.0, 0.0)) -> Evidence:
    """An :data:`Evidence` from the fragments' own views: the sum, over every other placed
    fragment m, of :func:`~mvdesc.registration.evidence.free_space_violation` between fragment
    k and m under their poses (k's surfaces where m's sensor saw through, or the reverse). A
    right placement leaves next to nothing; a symmetric wrong one puts walls in space some
    fragment saw empty, even when its registrations agree with each other. ``sample(k)``: the
    canonical sample (N, 3) metres of fragment k, each read once when first needed."""
    from ..ops.neighbours import RadiusIndex
    from ..registration.evidence import free_space_violation

    clouds: dict[int, tuple[np.ndarray, object]] = {}

    def cloud(k: int) -> tuple[np.ndarray, object]:
        if k not in clouds:
            pts = np.asarray(sample(k), dtype=np.float64)
            clouds[k] = (pts, RadiusIndex(pts))
        return clouds[k]

    def cost(k: int, poses: dict[int, np.ndarray]) -> float:
        src = cloud(k)[0]
        total = 0.0
        for m in sorted(poses):
            if m != k:
                tgt, tree = cloud(m)
                total += free_space_violation(src, tgt, np.linalg.inv(poses[m]) @ poses[k], sensor_origin, target_tree=tree)
        return total

    return cost
