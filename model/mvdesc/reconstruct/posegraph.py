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
    the graph), whether it was in the spanning tree, and the initial poses."""

    poses: dict[int, np.ndarray]
    unplaced: dict[int, str]
    kept: list[bool | None]
    in_tree: list[bool]
    initial: dict[int, np.ndarray] = field(default_factory=dict)


def spanning_tree(n: int, edges: list[Edge]) -> tuple[dict[int, np.ndarray], list[bool]]:
    """Initial poses of the fragments reachable from fragment 0 (fragment 0 at the identity)
    through the non-planted edges, grown from fragment 0 taking odometry edges first, then the
    most confident (then most inliers, then lowest indices) edge reaching a new fragment.
    Returns the poses and, per edge, whether it is in the tree."""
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
        if to in poses:
            continue
        poses[to] = poses[frm] @ ed.pose if to == ed.j else poses[frm] @ np.linalg.inv(ed.pose)
        in_tree[e] = True
        for e2 in adj[to]:
            other = edges[e2].j if edges[e2].i == to else edges[e2].i
            if other not in poses:
                heapq.heappush(heap, (rank(e2), e2, to))
    return poses, in_tree


def optimise(n: int, edges: list[Edge], max_correspondence_distance: float, edge_prune_threshold: float = 0.25,
             preference_loop_closure: float = 1.0) -> GraphResult:
    """Place the fragments: initial poses from :func:`spanning_tree`, then Open3D's
    ``global_optimization`` (Levenberg–Marquardt, the line process over the loop closures with
    ``edge_prune_threshold``, ``reference_node`` 0) over every edge between placed fragments.
    A fragment whose every path to fragment 0 went through pruned edges is unplaced. The caller
    limits Open3D's threads for reproducible sums."""
    o3d = open3d()
    reg = o3d.pipelines.registration
    initial, in_tree = spanning_tree(n, edges)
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
