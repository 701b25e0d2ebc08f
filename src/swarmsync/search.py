"""Stage 2: shortest paths on the roadmap [paper: A*, Eq. 4-6].

Edge cost is ``length * (1 + weight * max(0, 1 - clearance / reference))``: the paper's
relative-safety term, which makes edges that graze an inflated zone dearer and is zero for
edges with at least ``reference`` metres of clearance.  Costs are never below length, so the
Euclidean distance is an admissible heuristic for :func:`astar`.

The assignment needs the cost of every (drone, goal, approach node) triple.  Instead of one A*
per triple, one Dijkstra per approach node over the core graph (without starts and goals, so
no path runs through another drone's start or another goal) gives the cost to every start at
once; :func:`astar` answers single queries and is checked against Dijkstra in the tests.
Chosen paths are then shortened by string pulling (a node is dropped when the straight segment
that replaces it is still clear), keeping the last approach leg so the approach direction stays.

Shortest paths crowd: from one start area to one cluster of goals most drones take the same
gaps (at 256 drones, 70-76 drones share one chain of edges).  :func:`spread_paths` re-routes
drones that have time to spare off edges that carry more than ``SearchOptions.crowd_limit``
of them, to the same approaches by other gaps; the planner falls back on it when its ladder
fails on the shortest paths.
"""

from __future__ import annotations

from dataclasses import dataclass
from heapq import heappop, heappush
from itertools import count
from math import hypot, inf

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from swarmsync._checks import check, positive, real, whole
from swarmsync.geometry import string_pull
from swarmsync.roadmap import NodeKind, Roadmap

__all__ = [
    "PathTable",
    "SearchOptions",
    "astar",
    "drone_classes",
    "edge_costs",
    "extract_path",
    "search_paths",
    "shorten_path",
    "spread_paths",
]


@dataclass(frozen=True)
class SearchOptions:
    """Settings of the search.

    Attributes
    ----------
    clearance_weight:
        Weight of the clearance penalty, from 0 (pure shortest paths) to 100 (an edge that
        grazes a zone costs 101 times its length).
    clearance_reference:
        Clearance [m] beyond which an edge has no penalty, > 0.
    crowd_limit:
        Drones a roadmap edge may carry before :func:`spread_paths` re-routes some of them
        (an integer >= 1).
    spread_rounds:
        Rounds of :func:`spread_paths` over the drones on crowded edges (0: paths are never
        spread), at most 20.
    """

    clearance_weight: float = 0.5
    clearance_reference: float = 20.0
    crowd_limit: int = 12
    spread_rounds: int = 6

    def __post_init__(self) -> None:
        check(self, clearance_weight=real(0.0, 100.0), clearance_reference=positive(),
              crowd_limit=whole(1), spread_rounds=whole(0, 20))


def edge_costs(rm: Roadmap, options: SearchOptions | None = None) -> np.ndarray:
    """(E,) search cost of every roadmap edge, >= its length."""
    opt = options or SearchOptions()
    penalty = np.clip(1.0 - rm.clearance / opt.clearance_reference, 0.0, 1.0)
    return rm.length * (1.0 + opt.clearance_weight * penalty)


def _adjacency(n: int, edges: np.ndarray, cost: np.ndarray) -> csr_matrix:
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    return csr_matrix((np.concatenate([cost, cost]), (rows, cols)), shape=(n, n))


def astar(
    nodes: np.ndarray, adjacency: csr_matrix, source: int, target: int
) -> tuple[list[int], float]:
    """A* from ``source`` to ``target`` with the Euclidean heuristic.

    Parameters
    ----------
    nodes:
        (V, 2) node positions [m]; edge costs must be at least the Euclidean length.
    adjacency:
        (V, V) symmetric CSR matrix of edge costs.

    Returns
    -------
    The node sequence and its cost; ``([], inf)`` when the target is unreachable.
    """
    lists = getattr(adjacency, "_swarmsync_lists", None)
    if lists is None or lists[0] is not nodes:
        # Plain Python lists make the inner loop several times faster than numpy slicing per
        # node; they are built once per graph and kept on the matrix for later queries.
        xy = np.asarray(nodes, dtype=float)
        lists = (nodes, adjacency.indptr.tolist(), adjacency.indices.tolist(),
                 adjacency.data.tolist(), xy[:, 0].tolist(), xy[:, 1].tolist())
        adjacency._swarmsync_lists = lists
    _, indptr, indices, data, xs, ys = lists
    gx, gy = xs[target], ys[target]
    g = {source: 0.0}
    parent: dict[int, int] = {}
    closed: set[int] = set()
    # A counter breaks ties so the heap never compares node ids of equal priority unstably.
    tie = count()
    heap = [(hypot(xs[source] - gx, ys[source] - gy), next(tie), source)]
    while heap:
        _, _, v = heappop(heap)
        if v in closed:
            continue
        if v == target:
            path = [v]
            while path[-1] != source:
                path.append(parent[path[-1]])
            return path[::-1], g[v]
        closed.add(v)
        gv = g[v]
        for e in range(indptr[v], indptr[v + 1]):
            w = indices[e]
            if w in closed:
                continue
            cw = gv + data[e]
            if cw >= g.get(w, inf):
                continue
            g[w] = cw
            parent[w] = v
            heappush(heap, (cw + hypot(xs[w] - gx, ys[w] - gy), next(tie), w))
    return [], float("inf")


@dataclass(frozen=True)
class PathTable:
    """Costs and paths from every drone to every approach node of every goal.

    Attributes
    ----------
    cost:
        Per goal, an (N, A_g) array of path costs (inf where unreachable), from drone start
        through approach node ``approach[g][a]`` to the goal.
    first_hop:
        Per goal, (N, A_g) index of the core node the drone's start connects to first.
    predecessors:
        Per class of drones (``drone_class``), per goal, (A_g, V) Dijkstra predecessor
        arrays over the core graph of the edges that carry that class.
    drone_class:
        (N,) class of each drone: drones of one class are carried by the same edges (one
        class, 0, unless the roadmap has narrow passages, ``Roadmap.fits``).
    """

    cost: tuple[np.ndarray, ...]
    first_hop: tuple[np.ndarray, ...]
    predecessors: tuple[tuple[np.ndarray, ...], ...]
    drone_class: np.ndarray


def drone_classes(rm: Roadmap) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """The classes of drones that the same roadmap edges carry: each class's drones
    (indices) and its edges (a mask; ``None``: every edge), the largest drones first.
    One class of every drone unless the roadmap has narrow passages (``Roadmap.fits``)."""
    n = len(rm.start_nodes)
    if not rm.narrow or rm.fits is None or rm.drone_radii is None:
        return [(np.arange(n), None)]
    widths = np.unique(rm.fits[np.isfinite(rm.fits)])
    key = np.searchsorted(widths, rm.drone_radii, side="left")  # widths too narrow for each
    return [(np.flatnonzero(key == k), rm.usable(float(rm.drone_radii[key == k].max())))
            for k in np.unique(key)[::-1]]


def search_paths(rm: Roadmap, options: SearchOptions | None = None) -> PathTable:
    """Costs of all (drone, goal, approach) triples by one Dijkstra per approach node (and
    per class of drones, :func:`drone_classes`)."""
    cost = edge_costs(rm, options)
    kind = rm.kind
    core_edge = _core_edges(rm)
    # Start legs: start node -> first core node.
    n = len(rm.start_nodes)
    s_mask = kind[rm.edges[:, 1]] == NodeKind.START
    s_edges, s_cost = rm.edges[s_mask], cost[s_mask]
    start_of = np.searchsorted(rm.start_nodes, s_edges[:, 1])
    # Pad the start legs into an (N, max degree) table so the best first hop is one argmin.
    order = np.lexsort((s_edges[:, 0], start_of))
    s_edges, s_cost, start_of = s_edges[order], s_cost[order], start_of[order]
    first = np.searchsorted(start_of, np.arange(n))
    slot = np.arange(len(start_of)) - first[start_of]
    width = int(slot.max()) + 1 if len(slot) else 1
    hop_tab = np.full((n, width), -1, dtype=np.int64)
    hop_tab[start_of, slot] = s_edges[:, 0]
    leg_tab = np.full((n, width), np.inf)
    leg_tab[start_of, slot] = s_cost
    out_cost = [np.full((n, len(app)), np.inf) for app in rm.approach]
    out_hop = [np.full((n, len(app)), -1, np.int64) for app in rm.approach]
    out_pred: list[tuple[np.ndarray, ...]] = []
    drone_class = np.zeros(n, np.int64)
    for c, (members, usable) in enumerate(drone_classes(rm)):
        drone_class[members] = c
        carry = core_edge if usable is None else core_edge & usable
        adj = _adjacency(rm.n_nodes, rm.edges[carry], cost[carry])
        preds = []
        for gi, app in enumerate(rm.approach):
            if len(app) == 0:
                preds.append(np.zeros((0, rm.n_nodes), np.int64))
                continue
            dist, pred = dijkstra(adj, directed=False, indices=app, return_predecessors=True)
            goal_leg = np.linalg.norm(rm.nodes[app] - rm.nodes[rm.goal_nodes[gi]], axis=1)
            # total = start leg + dist(first hop, approach) + approach -> goal
            hops = hop_tab[members]
            via = np.where(hops[None] >= 0, dist[:, np.maximum(hops, 0)], np.inf)
            tot = leg_tab[members][None] + via  # (A, N, width)
            best = np.argmin(tot, axis=2)  # (A, N)
            gc = np.take_along_axis(tot, best[..., None], axis=2)[..., 0].T + goal_leg[None, :]
            hop = np.take_along_axis(np.broadcast_to(hops, tot.shape), best[..., None],
                                     axis=2)[..., 0].T
            out_cost[gi][members] = gc
            out_hop[gi][members] = np.where(np.isfinite(gc), hop, -1)
            preds.append(pred)
        out_pred.append(tuple(preds))
    return PathTable(tuple(out_cost), tuple(out_hop), tuple(out_pred), drone_class)


def _core_edges(rm: Roadmap) -> np.ndarray:
    """(E,) whether each roadmap edge is in the core graph: no start and no goal at either
    end (so that no path runs through another drone's start or another goal)."""
    kind = rm.kind
    core = (kind[rm.edges[:, 0]] < NodeKind.START) & (kind[rm.edges[:, 1]] < NodeKind.START)
    return core & (kind[rm.edges[:, 0]] != NodeKind.GOAL) & (kind[rm.edges[:, 1]] != NodeKind.GOAL)


def extract_path(rm: Roadmap, table: PathTable, drone: int, goal: int, a: int) -> np.ndarray:
    """Node indices of the path of ``drone`` through approach ``a`` of ``goal``, start to goal."""
    v = int(table.first_hop[goal][drone, a])
    if v < 0:
        return np.zeros(0, np.int64)
    return _walk(rm, drone, v, table.predecessors[table.drone_class[drone]][goal][a], goal)


def _walk(rm: Roadmap, drone: int, first: int, pred: np.ndarray, goal: int) -> np.ndarray:
    """Node indices from ``drone``'s start through core node ``first``, then along the
    predecessors ``pred`` (of a Dijkstra from an approach node) to it, and on to ``goal``."""
    seq, v = [int(rm.start_nodes[drone])], first
    while v >= 0:
        seq.append(v)
        v = int(pred[v])
    seq.append(int(rm.goal_nodes[goal]))
    return np.asarray(seq, dtype=np.int64)


def shorten_path(rm: Roadmap, points: np.ndarray, keep_last: int = 1) -> np.ndarray:
    """String-pull a polyline: drop interior points while the shortcut stays clear.

    Parameters
    ----------
    points:
        (P, 2) polyline [m] from start to its end.
    keep_last:
        Number of final segments left as they are (the approach leg).
    """
    pts = np.asarray(points, dtype=float)
    last = len(pts) - 1 - keep_last
    if last <= 1:
        return pts
    kept = string_pull(rm.zones, pts, last)
    return pts[np.concatenate([kept, np.arange(last + 1, len(pts))])]


#: A re-routed path may be at most this share of the fleet's longest path: the common arrival
#: time, which the longest path sets, does not grow.
_SPREAD_LENGTH = 0.99


def spread_paths(rm: Roadmap, table: PathTable, goal: np.ndarray, slot: np.ndarray,
                 options: SearchOptions | None = None) -> tuple[list[np.ndarray], int]:
    """Node paths of every drone to its assigned approach (``goal[d]``, ``slot[d]``), with
    drones re-routed off crowded edges, and how many drones were re-routed.

    Start from the paths of :func:`extract_path`.  An edge of the core graph that more than
    ``crowd_limit`` drones use is crowded.  In each round the drones on crowded edges, the
    one with the most time to spare (the shortest path) first, are re-routed one by one to
    their approach by a Dijkstra whose costs grow on crowded edges: an edge's cost is
    multiplied by ``1 + max(0, use + 1 - limit) / limit``, with ``use`` counting the others.
    A new path is taken when it costs less so and is no longer than
    :data:`_SPREAD_LENGTH` of the fleet's longest path (which sets the common arrival time);
    the uses are updated at once, so the next drone sees it.  Rounds stop when no edge is
    crowded or no drone moves.  Each drone keeps its approach node and its goal, so the
    assignment, its approach legs and their clashes stand.

    At 256 drones (seed 8) the most used edges carried 76 drones; after six rounds, 28.
    """
    opt = options or SearchOptions()
    n = len(goal)
    paths = [extract_path(rm, table, d, int(goal[d]), int(slot[d])) for d in range(n)]
    if opt.spread_rounds == 0 or n == 0:
        return paths, 0
    limit = float(opt.crowd_limit)
    cost = edge_costs(rm, opt)
    kind = rm.kind
    ce = np.flatnonzero(_core_edges(rm))
    eu, ev = rm.edges[ce, 0], rm.edges[ce, 1]
    edge_of: dict[tuple[int, int], int] = {}
    for k, (u, v) in enumerate(zip(eu.tolist(), ev.tolist(), strict=True)):
        edge_of[u, v] = edge_of[v, u] = k

    def core_edges(p: np.ndarray) -> np.ndarray:
        hops = zip(p[:-1].tolist(), p[1:].tolist(), strict=True)
        return np.array([edge_of[h] for h in hops if h in edge_of], dtype=np.int64)

    used = [core_edges(p) for p in paths]
    use = np.zeros(len(ce))
    for e in used:
        np.add.at(use, e, 1.0)
    if not (use > limit).any():
        return paths, 0
    # the core graph, its entries' places in the matrix (its costs change drone by drone)
    rows, cols = np.concatenate([eu, ev]), np.concatenate([ev, eu])
    adj = csr_matrix((np.arange(1.0, 2 * len(ce) + 1), (rows, cols)),
                     shape=(rm.n_nodes, rm.n_nodes))
    place = np.empty(2 * len(ce), dtype=np.int64)
    place[adj.data.astype(np.int64) - 1] = np.arange(2 * len(ce))
    base = cost[ce]
    legs: dict[int, list[tuple[int, float]]] = {}
    s_mask = kind[rm.edges[:, 1]] == NodeKind.START
    for (c, st), w in zip(rm.edges[s_mask].tolist(), cost[s_mask].tolist(), strict=True):
        legs.setdefault(st, []).append((c, w))

    def length(p: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(rm.nodes[p], axis=0), axis=1).sum())

    lengths = np.array([length(p) for p in paths])
    longest = _SPREAD_LENGTH * float(lengths.max())
    carry: list[np.ndarray | None] = [None] * n  # each drone's core edges that carry it
    for members, edges_of_class in drone_classes(rm):
        for d in members.tolist():
            carry[d] = None if edges_of_class is None else edges_of_class[ce]
    moved: set[int] = set()
    for _ in range(opt.spread_rounds):
        changed = False
        for d in np.argsort(lengths, kind="stable").tolist():
            if not (use[used[d]] > limit).any():
                continue
            np.add.at(use, used[d], -1.0)
            weight = base * (1.0 + np.maximum(0.0, use + 1.0 - limit) / limit)
            if carry[d] is not None:  # a narrow passage that does not carry this drone
                weight = np.where(carry[d], weight, np.inf)
            adj.data[place] = np.concatenate([weight, weight])
            g, a = int(goal[d]), int(slot[d])
            dist, pred = dijkstra(adj, directed=False, indices=int(rm.approach[g][a]),
                                  return_predecessors=True)
            start = int(rm.start_nodes[d])
            hops = [(dist[c] + w, c) for c, w in legs.get(start, []) if np.isfinite(dist[c])]
            if hops:
                p = _walk(rm, d, min(hops)[1], pred, g)
                edges = core_edges(p)
                if (length(p) <= longest and weight[edges].sum() < weight[used[d]].sum() - 1e-9
                        and not np.array_equal(p, paths[d])):
                    paths[d], used[d], lengths[d] = p, edges, length(p)
                    moved.add(d)
                    changed = True
            np.add.at(use, used[d], 1.0)
        if not changed or not (use > limit).any():
            break
    return paths, len(moved)
