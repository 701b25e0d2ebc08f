"""Stage 1: the Delaunay roadmap [paper: Delaunay map].

Qhull triangulates the zone centres together with points on the world boundary (the paper's
super-triangle becomes the boundary).  Path nodes sit on triangle edges, at the centre of the
free gap between the two circles (the paper's edge midpoint for equal radii, safer otherwise);
an edge whose gap is narrower than the drone's diameter gets no node.  Every triangle also gets
a node at its centroid when that point is free, which keeps triangles with one blocked edge
connected.  Nodes of one triangle connect to each other where the straight connection clears
every inflated zone (exact segment-circle distance).

The zones are inflated by the fleet's largest radius plus a margin, so one roadmap serves
every drone.  Where the radii differ, that shuts a gap that only the smaller drones fit;
where a start or a goal would be cut off by it, a *narrow passage* that carries only the
drones it fits joins it again (:attr:`Roadmap.fits`; :func:`build_roadmap`).

Beyond the paper, each goal gets a ring of *approach nodes* (``approach_bearings`` directions at
``approach_distance`` from it) in addition to its nearest visible roadmap nodes: these are the
approach directions that drones sharing a goal choose from.  Starts connect to the visible nodes
of their triangle and to their nearest visible nodes.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import Delaunay, QhullError, cKDTree

from swarmsync._checks import check, flag, real, whole
from swarmsync.geometry import ZoneSet, segment_clearance, string_pull
from swarmsync.scenario import Scenario

__all__ = ["MAX_MARGIN", "NodeKind", "Roadmap", "RoadmapOptions", "build_roadmap",
           "free_raster", "shortest_approach"]


class NodeKind:
    """Integer tags of :attr:`Roadmap.kind`."""

    GAP = 0
    CENTROID = 1
    APPROACH = 2
    START = 3
    GOAL = 4


#: Largest planning margin [m] (:attr:`RoadmapOptions.margin`, and the assignment's and the
#: relative corridors'): a margin is room for numerical error and tracking, and metres more
#: would close gaps the scenario leaves open (reported as zones enclosing a goal or drone).
MAX_MARGIN = 10.0

#: Most segment-zone pairs the roadmap's batched visibility tests take at once.
_CLEARANCE_BATCH = 200_000


@dataclass(frozen=True)
class RoadmapOptions:
    """Settings of the roadmap.

    Attributes
    ----------
    margin:
        Planning margin [m] added to every zone's inflation (zone radius + drone radius),
        from 0 to :data:`MAX_MARGIN`.
    goal_neighbours:
        Nearest visible roadmap nodes each goal connects to (paper: 3), from 1 to 20 (of the
        24 nearest nodes, those visible).
    start_neighbours:
        Nearest visible nodes each start connects to, besides its triangle's nodes, from 1 to
        16 (of the 16 nearest).
    approach_bearings:
        Number of evenly spaced approach directions tried around every goal, from 1 to 360.
        Where the goals cannot hold the fleet through them, the planner tries again with
        more: those of :data:`~swarmsync.pipeline.FINER_BEARINGS` (24, then 72) that are.
    approach_distance:
        Distance [m] of the ring approach nodes from the goal, as a multiple of its
        ``arrival_radius`` (at least 20 m), from 1 to 100.
    short_approaches:
        Where a ring node at ``approach_distance`` would lie outside the world or in a zone,
        or its leg from the goal would cross one, put it at the farthest of
        :data:`_SHORT_STEPS` points of its bearing that is free, down to a quarter of that
        distance and :func:`shortest_approach` (1.5 times the arrival radius, and 5 m
        beyond it), instead of leaving the bearing out.  Off by default: the planner turns
        it on where the goals cannot hold the fleet otherwise
        (:data:`~swarmsync.pipeline.FINER_BEARINGS`).
    """

    margin: float = 0.25
    goal_neighbours: int = 3
    start_neighbours: int = 4
    approach_bearings: int = 12
    approach_distance: float = 4.0
    short_approaches: bool = False

    def __post_init__(self) -> None:
        check(self, margin=real(0.0, MAX_MARGIN), goal_neighbours=whole(1, 20),
              start_neighbours=whole(1, 16), approach_bearings=whole(1, 360),
              approach_distance=real(1.0, 100.0), short_approaches=flag())


@dataclass(frozen=True)
class Roadmap:
    """The search graph.

    Attributes
    ----------
    nodes:
        (V, 2) node positions [m].
    kind:
        (V,) :class:`NodeKind` tags.
    edges:
        (E, 2) node index pairs, undirected, ``edges[:, 0] < edges[:, 1]``.
    length:
        (E,) edge lengths [m].
    clearance:
        (E,) clearance [m] of each edge from the inflated zones: >= 0, except on the edges
        of narrow passages (see ``fits``).
    start_nodes, goal_nodes:
        (N,) and (G,) node indices of drone starts and goals.
    approach:
        Per goal, the node indices adjacent to it (the approach directions).
    zones:
        The inflated keep-out zones used (radius + max drone radius + margin).
    points, triangles:
        The triangulated points (P, 2) and triangles (T, 3), for figures.
    fits:
        (E,) largest drone radius [m] each edge may carry: ``inf`` on every edge that clears
        the inflated zones (it carries every drone), less on the edges of *narrow passages*,
        which only drones smaller than the largest fit (added only where a start or a goal
        is cut off from the rest of the roadmap otherwise; see :func:`build_roadmap`).
        ``None``: ``inf`` everywhere.
    drone_radii:
        (N,) radius [m] of each drone, whose start is ``start_nodes[i]`` (``build_roadmap``
        sets it; with ``None``, as with ``fits=None``, every edge carries every drone).
    margin:
        The planning margin [m] of ``zones`` beyond the largest drone radius
        (:attr:`RoadmapOptions.margin`).
    bearings:
        The approach bearings of every goal's ring (:attr:`RoadmapOptions.approach_bearings`):
        those of ``approach[g]`` that are :attr:`NodeKind.APPROACH` nodes, or fewer
        (:meth:`lost_bearings`).
    """

    nodes: np.ndarray
    kind: np.ndarray
    edges: np.ndarray
    length: np.ndarray
    clearance: np.ndarray
    start_nodes: np.ndarray
    goal_nodes: np.ndarray
    approach: tuple[np.ndarray, ...]
    zones: ZoneSet
    points: np.ndarray
    triangles: np.ndarray
    fits: np.ndarray | None = None
    drone_radii: np.ndarray | None = None
    margin: float = RoadmapOptions.margin
    bearings: int = RoadmapOptions.approach_bearings

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    def lost_bearings(self, g: int) -> int:
        """How many of goal ``g``'s approach bearings have no ring node: their node lay
        outside the world or in a zone, or its leg from the goal crossed one."""
        app = self.approach[g]
        return self.bearings - int(np.count_nonzero(self.kind[app] == NodeKind.APPROACH))

    def usable(self, radius: float) -> np.ndarray | None:
        """(E,) whether each edge carries a drone of ``radius`` [m]; ``None`` when every
        edge does."""
        if self.fits is None or bool((self.fits >= radius).all()):
            return None
        return self.fits >= radius

    @property
    def narrow(self) -> bool:
        """Whether some edge does not carry some drone (a narrow passage, ``fits``)."""
        return (self.fits is not None and self.drone_radii is not None
                and bool((self.fits < float(self.drone_radii.max())).any()))


def _boundary_points(bounds: tuple[float, float, float, float], spacing: float) -> np.ndarray:
    xmin, ymin, xmax, ymax = bounds
    pts = []
    for (x0, y0), (x1, y1) in (
        ((xmin, ymin), (xmax, ymin)),
        ((xmax, ymin), (xmax, ymax)),
        ((xmax, ymax), (xmin, ymax)),
        ((xmin, ymax), (xmin, ymin)),
    ):
        n = max(1, int(np.ceil(np.hypot(x1 - x0, y1 - y0) / spacing)))
        s = np.arange(n) / n
        pts.append(np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)]))
    return np.vstack(pts)


def _side_code(p: np.ndarray, bounds: tuple[float, float, float, float]) -> np.ndarray:
    """Bit mask of the boundary sides each point lies on (0 for interior points)."""
    xmin, ymin, xmax, ymax = bounds
    tol = 1e-9 * max(xmax - xmin, ymax - ymin)
    return (
        (np.abs(p[:, 0] - xmin) < tol) * 1
        | (np.abs(p[:, 0] - xmax) < tol) * 2
        | (np.abs(p[:, 1] - ymin) < tol) * 4
        | (np.abs(p[:, 1] - ymax) < tol) * 8
    )


def _inside(p: np.ndarray, bounds: tuple[float, float, float, float]) -> np.ndarray:
    xmin, ymin, xmax, ymax = bounds
    return (p[:, 0] >= xmin) & (p[:, 0] <= xmax) & (p[:, 1] >= ymin) & (p[:, 1] <= ymax)


def _visible_pairs(
    zones: ZoneSet, nodes: np.ndarray, src: np.ndarray, dst: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (src, dst) node pairs whose segment clears the zones, and their clearance."""
    if len(src) == 0:
        return src, dst, np.zeros(0)
    clr = zones.segment_clearance(nodes[src], nodes[dst])
    ok = clr >= 0.0
    return src[ok], dst[ok], clr[ok]


@dataclass(frozen=True)
class _Parts:
    """The parts (connected components) of a roadmap's core graph, and which of them its
    starts and goals touch.

    Attributes
    ----------
    part:
        (V_core,) the part of each core node.
    cut:
        The parts that a start cut off from every goal, or a goal cut off from every start,
        touches (a start's parts and a goal's are cut off when no part touches both).
    starts_in, goals_in:
        The parts each start touches, and each goal.
    """

    part: np.ndarray
    cut: list[int]
    starts_in: list[set[int]]
    goals_in: list[set[int]]

    @property
    def of_starts(self) -> set[int]:
        """The parts that some start touches."""
        return set().union(*self.starts_in)

    @property
    def of_goals(self) -> set[int]:
        """The parts that some goal touches."""
        return set().union(*self.goals_in)

    def ways(self, parts: list[int]) -> list[tuple[int, list[int]]]:
        """Each of ``parts`` (cut off) with the parts a way out of it should reach: those a
        goal touches for a part a start touches, else those a start touches."""
        of_starts, of_goals = self.of_starts, self.of_goals
        return [(p, sorted((of_goals if p in of_starts else of_starts) - {p})) for p in parts]


def _cut_parts(n_core: int, goal_nodes: np.ndarray, start_nodes: np.ndarray, a: np.ndarray,
               b: np.ndarray) -> _Parts:
    """The :class:`_Parts` of the core graph (the first ``n_core`` nodes) of edges
    ``a``-``b``."""
    core = (a < n_core) & (b < n_core)
    _, part = connected_components(
        coo_matrix((np.ones(int(core.sum())), (a[core], b[core])), shape=(n_core, n_core)),
        directed=False)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    touch = (lo < n_core) & (hi >= n_core)
    end, at = hi[touch], part[lo[touch]]
    starts_in = [set(at[end == v].tolist()) for v in start_nodes]
    goals_in = [set(at[end == v].tolist()) for v in goal_nodes]
    of_starts, of_goals = set().union(*starts_in), set().union(*goals_in)
    cut: set[int] = set()
    for parts in starts_in:
        if parts and not parts & of_goals:
            cut |= parts
    for parts in goals_in:
        if parts and not parts & of_starts:
            cut |= parts
    return _Parts(part, sorted(cut), starts_in, goals_in)


def _bridges(zones: ZoneSet, nodes: np.ndarray, n_core: int, goal_nodes: np.ndarray,
             start_nodes: np.ndarray, src: np.ndarray, dst: np.ndarray,
             ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray] | None, _Parts]:
    """Edges that join a start cut off from every goal (or a goal cut off from every start)
    to the rest of the roadmap (``None`` when none is cut off), and :func:`_cut_parts` of
    the roadmap with them.

    Paths run through the core of the roadmap (its first ``n_core`` nodes: gap, centroid and
    approach nodes; never through a start or a goal).  The roadmap joins only the nodes of
    one triangle, and overlapping zones leave triangles without nodes: the core can split
    where free space does not (of 300 random scenarios with overlapping zones, 19 drones
    were refused as walled in that a flood fill of the free space, inflated as the roadmap
    inflates, joined to their goals).  Each core node of a part that a cut-off start or
    goal touches is joined to its ``_BRIDGE_NEIGHBOURS`` nearest core nodes of other parts
    that it sees, round after round, until every start reaches a goal and every goal a
    start, or no part can be joined.  A roadmap where they all do is unchanged.
    """
    src_all, dst_all, clr_all = [src], [dst], []
    tree = cKDTree(nodes[:n_core]) if n_core else None
    for round_ in range(_BRIDGE_ROUNDS + 1):
        parts = _cut_parts(n_core, goal_nodes, start_nodes, np.concatenate(src_all),
                           np.concatenate(dst_all))
        part, cut = parts.part, parts.cut
        if not cut or tree is None or round_ == _BRIDGE_ROUNDS:
            break
        mine = np.flatnonzero(np.isin(part, cut))
        _, near = tree.query(nodes[mine], k=min(n_core, _BRIDGE_NEIGHBOURS + 1))
        near = np.asarray(near).reshape(len(mine), -1)
        u, v = np.repeat(mine, near.shape[1]), near.ravel()
        other = part[u] != part[v]
        u, v = u[other], v[other]
        clr = zones.segment_clearance(nodes[u], nodes[v]) if len(zones) else np.full(len(u), np.inf)
        ok = clr >= 0.0
        if not ok.any():
            break
        src_all.append(u[ok])
        dst_all.append(v[ok])
        clr_all.append(clr[ok])
    if not clr_all:
        return None, parts
    return (np.concatenate(src_all[1:]), np.concatenate(dst_all[1:]),
            np.concatenate(clr_all)), parts


def _passages(zones: ZoneSet, core: np.ndarray, part: np.ndarray,
              cut: list[tuple[int, list[int]]], bounds: tuple[float, float, float, float],
              ) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints through free space from each cut-off part ``p`` of the core graph to one of
    its parts ``to`` (``cut`` holds the pairs ``(p, to)``, :meth:`_Parts.ways`), where no
    node of one sees a node of the other (:func:`_bridges` found none): (P, 2) new nodes,
    and (E, 2) edges between them and core nodes (new node ``j`` is ``len(core) + j``).

    A raster of the world (:func:`free_raster`) marks the cells whose centre
    clears every inflated zone by three quarters of a cell, so that the segment between two
    neighbouring free centres clears the zones, and so does the one from a node to its
    cell's centre.  A shortest 8-connected path of free cells runs from the nodes of the
    cut-off part to the nearest node of its target parts; string pulling keeps its turns
    (each edge tested exactly against the zones).  Passages narrower than about two cells
    stay shut.  At 600 random worlds (``benchmarks/random_worlds.py 600 104``) the
    passages let 10 more fleets out of 34 refused as walled in.
    """
    x0, y0 = bounds[:2]
    free, xs, ys = free_raster(zones, bounds)
    nx, ny = free.shape
    dx, dy = (bounds[2] - x0) / nx, (bounds[3] - y0) / ny  # as free_raster has them
    ci = np.clip(((core[:, 0] - x0) / dx).astype(int), 0, nx - 1)
    cj = np.clip(((core[:, 1] - y0) / dy).astype(int), 0, ny - 1)
    at = ci * ny + cj
    usable = free.ravel()[at]
    idx = np.arange(nx * ny).reshape(nx, ny)
    # each free cell's room: the distance [m] from its centre to the nearest shut cell's
    room = ndimage.distance_transform_edt(free, sampling=(dx, dy)).ravel()
    a_l, b_l, w_l = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        i_sl = slice(0, nx - di)
        j_sl = slice(0, ny - dj) if dj >= 0 else slice(-dj, ny)
        a = idx[i_sl, j_sl].ravel()
        b = a + di * ny + dj
        ok = free.ravel()[a] & free.ravel()[b]
        a_l.append(a[ok])
        b_l.append(b[ok])
        near = np.minimum(room[a[ok]], room[b[ok]])
        w_l.append(math.hypot(di * dx, dj * dy)
                   * (1.0 + _PASSAGE_WEIGHT * np.maximum(0.0, 1.0 - near / _PASSAGE_ROOM)))
    graph = coo_matrix((np.concatenate(w_l), (np.concatenate(a_l), np.concatenate(b_l))),
                       shape=(nx * ny, nx * ny)).tocsr()
    new: list[np.ndarray] = []
    edges: list[tuple[int, int]] = []
    for p, to in cut:
        srcs = np.flatnonzero((part == p) & usable)
        dsts = np.flatnonzero(np.isin(part, to) & usable)
        if len(srcs) == 0 or len(dsts) == 0:
            continue
        dist, pred, origin = dijkstra(graph, directed=False, indices=np.unique(at[srcs]),
                                      return_predecessors=True, min_only=True)
        reach = dist[at[dsts]]
        if not np.isfinite(reach).any():
            continue
        target = int(dsts[np.argmin(reach)])
        chain = [int(at[target])]
        while pred[chain[-1]] >= 0:
            chain.append(int(pred[chain[-1]]))
        source = int(srcs[np.flatnonzero(at[srcs] == origin[at[target]])[0]])
        cells = np.asarray(chain)
        points = np.vstack([core[target], np.column_stack([xs[cells // ny], ys[cells % ny]]),
                            core[source]])
        points = points[_pull_through(zones, points, room[cells])]
        ids = [target, *(len(core) + len(new) + k for k in range(len(points) - 2)), source]
        new.extend(points[1:-1])
        edges.extend(itertools.pairwise(ids))
    return (np.asarray(new, dtype=float).reshape(-1, 2),
            np.asarray(edges, dtype=np.int64).reshape(-1, 2))


def _pull_through(zones: ZoneSet, points: np.ndarray, room: np.ndarray) -> np.ndarray:
    """Indices of the points of a passage (``points``: a node, the raster cells' centres,
    a node) that string pulling keeps, keeping it in the middle of its narrowest stretch.

    Pulled taut, a path bends around the walls of the gaps it passes, so a passage through
    a narrow gap had its corner in the gap, where the corridors of both its segments are
    thinnest, and a drone could not turn there within its limits (a wall with a 2 m gap for
    a 0.25 m drone).  The stretch of cells with less than :data:`_NARROW_STRETCH` times the
    least ``room`` (the cells' room, in order) is pulled on its own, and the parts before
    and after it too, all keeping half the least room from the zones: the passage crosses
    the narrow stretch on its centre line, in one straight segment where it can, and turns
    where there is room.  Of 70 walls with a gap of 2-8 m and a drone behind that fits it
    with the margin to spare (two samples, a script not kept), all 70 planned with the
    stretch at 8 times the least room; of the first 30, 29 at 4 times, 28 at twice, 27
    pulled whole (keeping half the room) and 26 pulled taut.  Walls nearer the edge of
    that sample (their gap 2 (r + 0.4) + 0.4 m wide plus up to 0.3 m, a third of them with
    its centre at 60 m and the drone's start at 30 m, so that the passage enters the gap
    at a slant; two samples of 40): 74 of 80 planned at 8 times (the others could not
    follow their corridors into the gap), 80 of 80 at 16 times, 40 of 40 at 12.
    """
    least = int(np.argmin(room))
    narrow = room < _NARROW_STRETCH * room[least]
    lo, hi = least, least
    while lo > 0 and narrow[lo - 1]:
        lo -= 1
    while hi < len(room) - 1 and narrow[hi + 1]:
        hi += 1
    keep = ZoneSet(zones.centers, zones.radii + 0.5 * float(room[least]))
    cuts = sorted({0, lo + 1, hi + 1, len(points) - 1})  # (points has a node at each end)
    kept = [0]
    for a, b in itertools.pairwise(cuts):
        kept.extend((a + string_pull(keep, points[a : b + 1]))[1:].tolist())
    return np.asarray(kept)


@dataclass(frozen=True)
class _Graph:
    """A roadmap being built: its nodes (core nodes first, then goals, then starts), their
    kinds, its edges, and where the goals and starts are."""

    nodes: np.ndarray
    kind: np.ndarray
    edges: np.ndarray
    n_core: int
    goal_nodes: np.ndarray
    start_nodes: np.ndarray

    def with_passage(self, added: np.ndarray, links: np.ndarray) -> _Graph:
        """The graph with core nodes ``added`` and edges ``links`` (:func:`_passages`: new
        node ``j`` is ``n_core + j``) appended after the edges it has."""
        shift, n = len(added), self.n_core
        if shift == 0 and len(links) == 0:
            return self
        return _Graph(np.vstack([self.nodes[:n], added, self.nodes[n:]]),
                      np.concatenate([self.kind[:n], np.full(shift, NodeKind.GAP, np.int8),
                                      self.kind[n:]]),
                      np.vstack([np.where(self.edges >= n, self.edges + shift, self.edges),
                                 links]),
                      n + shift, self.goal_nodes + shift, self.start_nodes + shift)


def _narrow_passages(sc: Scenario, margin: float, zones: ZoneSet, graph: _Graph,
                     clearance: np.ndarray, fits: np.ndarray,
                     ) -> tuple[_Graph, np.ndarray, np.ndarray]:
    """``graph`` with passages that only drones smaller than the largest fit, from each part
    of its core still cut off (:func:`_cut_parts`), and the clearances and ``fits`` of its
    edges with theirs.

    The roadmap inflates every zone by the largest drone radius, so a gap that only the
    smaller drones of a mixed fleet fit through is shut to them all (of 600 random worlds,
    ``benchmarks/random_worlds.py 600 104``, 7 drones refused as walled in had a way out at
    their own radius).  The smaller radii wanted, largest first, get :func:`_passages`
    through the zones inflated by that radius plus the margin: a part that a drone's start
    touches wants that drone's radius if it is smaller than the largest, a part that a goal
    touches the smallest radius.  Each edge of a passage carries the drones up to the
    radius it clears (``Roadmap.fits``, exact); the search gives each drone only the edges
    that carry it.  At most :data:`_NARROW_ROUNDS` radii are tried.
    """
    radii = sc.drone_radii
    largest = float(radii.max())
    tried: set[float] = set()
    bare = ZoneSet.inflated(sc.zone_centers, sc.zone_radii, margin)
    for _ in range(_NARROW_ROUNDS):
        e = graph.edges
        parts = _cut_parts(graph.n_core, graph.goal_nodes, graph.start_nodes, e[:, 0], e[:, 1])
        if not parts.cut:
            break
        # each cut-off part: the radii that want a way out of it
        wanted: dict[int, set[float]] = {p: set() for p in parts.cut}
        for k, touched in enumerate(parts.starts_in):
            for p in touched & wanted.keys():
                if radii[k] < largest:
                    wanted[p].add(float(radii[k]))
        for touched in parts.goals_in:
            for p in touched & wanted.keys():
                wanted[p].add(float(radii.min()))
        options = sorted({r for rs in wanted.values() for r in rs} - tried, reverse=True)
        if not options:
            break
        r = options[0]
        tried.add(r)
        ways = parts.ways([p for p in parts.cut if any(w <= r for w in wanted[p])])
        own = ZoneSet.inflated(sc.zone_centers, sc.zone_radii, r + margin)
        added, links = _passages(own, graph.nodes[: graph.n_core], parts.part, ways,
                                 sc.bounds)
        if len(links) == 0:
            continue
        graph = graph.with_passage(added, links)
        a, b = graph.nodes[links[:, 0]], graph.nodes[links[:, 1]]
        clearance = np.concatenate([clearance, zones.segment_clearance(a, b)])
        room = bare.segment_clearance(a, b)
        fits = np.concatenate([fits, np.where(room >= largest, np.inf, room)])
    return graph, clearance, fits


#: Most radii :func:`_narrow_passages` tries.
_NARROW_ROUNDS = 4
#: Distances tried along a bearing whose ring node is not free
#: (:attr:`RoadmapOptions.short_approaches`): evenly from ``approach_distance`` down.
_SHORT_STEPS = 8


def shortest_approach(arrival_radius: float) -> float:
    """Least distance [m] of a short approach node from its goal
    (:attr:`RoadmapOptions.short_approaches`): 1.5 times the arrival radius, and at least
    5 m beyond it, so that the leg from the node to the arrival point on the ring, at the
    arrival radius, is half that radius long and no shorter than 5 m."""
    return max(1.5 * arrival_radius, arrival_radius + 5.0)


def free_raster(zones: ZoneSet, bounds: tuple[float, float, float, float],
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A raster of the world of at most :data:`_PASSAGE_CELLS` cells: (nx, ny) whether each
    cell's centre clears every zone of ``zones`` by three quarters of a cell (so the segment
    between neighbouring free centres clears them), and the centres' x and y [m]."""
    x0, y0, x1, y1 = bounds
    res = max(math.sqrt((x1 - x0) * (y1 - y0) / _PASSAGE_CELLS), 1e-3)
    nx, ny = max(int((x1 - x0) / res), 1), max(int((y1 - y0) / res), 1)
    dx, dy = (x1 - x0) / nx, (y1 - y0) / ny
    xs, ys = x0 + (np.arange(nx) + 0.5) * dx, y0 + (np.arange(ny) + 0.5) * dy
    free = np.ones((nx, ny), dtype=bool)
    for c, r in zip(zones.centers, zones.radii + 0.75 * max(dx, dy), strict=True):
        i0, i1 = np.searchsorted(xs, [c[0] - r, c[0] + r])
        j0, j1 = np.searchsorted(ys, [c[1] - r, c[1] + r])
        if i0 < i1 and j0 < j1:
            gx, gy = np.meshgrid(xs[i0:i1] - c[0], ys[j0:j1] - c[1], indexing="ij")
            free[i0:i1, j0:j1] &= gx**2 + gy**2 >= r**2
    return free, xs, ys


#: Most cells of the raster that :func:`_passages` searches.
_PASSAGE_CELLS = 1_000_000
#: A step of a passage through a cell with room ``c`` [m] costs its length times
#: ``1 + _PASSAGE_WEIGHT * max(0, 1 - c / _PASSAGE_ROOM)``: passages keep to the middle of
#: narrow gaps and away from walls, as the roadmap's gap nodes do.
_PASSAGE_WEIGHT = 2.0
_PASSAGE_ROOM = 5.0
#: A passage's narrowest stretch, crossed on its own (:func:`_pull_through`): its cells of
#: less than this many times the least room.
_NARROW_STRETCH = 16.0


#: Nearest nodes each node of a cut-off part of the roadmap may be joined to
#: (:func:`_bridges`), and most rounds of joining.
_BRIDGE_NEIGHBOURS = 12
_BRIDGE_ROUNDS = 8


def _ways_out(zones: ZoneSet, core: np.ndarray, start: np.ndarray, radius: float,
              inflation: float, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``k`` nearest core nodes (indices, clearances) visible from a ``start`` that lies
    inside the fleet's inflated zones, through the zones inflated only as far as the start
    itself allows (never less than the drone's ``radius``, never more than ``inflation``).

    The roadmap inflates every zone by the largest drone radius plus the margin.  A drone
    of a smaller radius, or one whose start is within the margin of a zone, may start inside
    that inflation while meeting the contract (a drone of 0.5 m, 2 m from a zone's edge, in
    a fleet of 3 m drones): no segment from it cleared the inflated zones, and the drone was
    refused as walled in.  Its first leg now leaves the zones it starts near no closer than
    it starts (and no closer than its radius); the corridors keep the same room
    (:func:`~swarmsync.safe_corridors.build_corridors`).
    """
    own = _room_zones(zones, start, radius, inflation)
    found = np.argsort(np.linalg.norm(core - start, axis=1), kind="stable")[: max(64, k)]
    clr = own.segment_clearance(np.repeat(start[None], len(found), 0), core[found])
    ok = clr >= 0.0
    return found[ok][:k], clr[ok][:k]


def _room_zones(zones: ZoneSet, point: np.ndarray, least: float, inflation: float) -> ZoneSet:
    """``zones`` (inflated by ``inflation``) inflated instead only as far as ``point`` allows:
    by what it has from each, never less than ``least`` and never more than ``inflation``
    (legs from a start or to a goal that lies inside the fleet's inflated zones)."""
    room = np.linalg.norm(zones.centers - point, axis=1) - (zones.radii - inflation)
    return ZoneSet(zones.centers, zones.radii - inflation
                   + np.clip(room - _START_ROOM, least, inflation))


#: How far [m] inside what its start (or goal) allows a leg out of the fleet's inflated zones
#: keeps from them (:func:`_room_zones`): the start itself then clears them.
_START_ROOM = 1e-9


def _containing_triangle(points: np.ndarray, triangles: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(P,) index of a triangle containing each point (-1 if none), by barycentric signs.

    (Qhull's ``find_simplex`` first builds every triangle's barycentric transform through
    LAPACK, which costs far more than this test for the few points asked here.)
    """
    a, b, c = (points[triangles[:, k]] for k in range(3))

    def cross(o: np.ndarray, u: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (u[:, 0] - o[:, 0]) * (q[:, None, 1] - o[:, 1]) - \
               (u[:, 1] - o[:, 1]) * (q[:, None, 0] - o[:, 0])

    d1, d2, d3 = cross(a, b, p), cross(b, c, p), cross(c, a, p)  # (P, T)
    tol = -1e-9 * float(np.abs(points).max() + 1.0) ** 2
    inside = ((d1 >= tol) & (d2 >= tol) & (d3 >= tol)) | ((d1 <= -tol) & (d2 <= -tol) &
                                                         (d3 <= -tol))
    return np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)


def build_roadmap(sc: Scenario, options: RoadmapOptions | None = None) -> Roadmap:
    """Build the roadmap of scenario ``sc`` (stage 1).

    The zones are inflated by the largest drone radius plus ``options.margin`` so that one
    roadmap serves the whole fleet.  Where that cuts a start off from every goal (or a goal
    from every start), the roadmap is joined again: through nodes in sight of each other
    (:func:`_bridges`), waypoints through a passage that no node sees (:func:`_passages`),
    and last, passages that only drones smaller than the largest fit
    (:func:`_narrow_passages`, :attr:`Roadmap.fits`).  A roadmap where every start reaches
    a goal is built without them.
    """
    opt = options or RoadmapOptions()
    bounds = sc.bounds
    r_drone = float(sc.drone_radii.max())
    zones = ZoneSet.inflated(sc.zone_centers, sc.zone_radii, r_drone + opt.margin)
    width, height = bounds[2] - bounds[0], bounds[3] - bounds[1]
    spacing = np.sqrt(width * height / max(len(zones), 4))

    # -- triangulation -------------------------------------------------------------------
    bpts = _boundary_points(bounds, spacing)
    centers = zones.centers
    radii = zones.radii
    keep = _inside(centers, bounds) if len(centers) else np.zeros(0, bool)
    points = np.vstack([centers[keep], bpts]) if keep.any() else bpts
    prad = np.concatenate([radii[keep], np.zeros(len(bpts))])
    # Duplicate centres (concentric zones) would make Qhull drop points: keep the largest.
    order = np.lexsort((-prad, points[:, 1], points[:, 0]))
    points, prad = points[order], prad[order]
    _, first = np.unique(np.round(points, 9), axis=0, return_index=True)
    points, prad = points[np.sort(first)], prad[np.sort(first)]
    try:
        tri = Delaunay(points)
    except QhullError:  # pragma: no cover - the boundary corners make this non-degenerate
        tri = Delaunay(points, qhull_options="QJ")
    simplices = tri.simplices

    # -- gap nodes on triangle edges ------------------------------------------------------
    e = np.sort(np.vstack([simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]]),
                axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(3, -1).T  # (T, 3) edge ids of each triangle
    pa, pb = points[uniq[:, 0]], points[uniq[:, 1]]
    ra, rb = prad[uniq[:, 0]], prad[uniq[:, 1]]
    d = np.linalg.norm(pb - pa, axis=1)
    gap = d - ra - rb
    u = (pb - pa) / np.maximum(d, 1e-12)[:, None]
    gap_pt = pa + u * (ra + 0.5 * gap)[:, None]
    side = _side_code(pa, bounds) & _side_code(pb, bounds)
    has_node = (gap > 0) & (side == 0)
    has_node &= _inside(gap_pt, bounds)
    has_node &= zones.point_clearance(gap_pt) >= 0 if len(zones) else True
    edge_node = np.full(len(uniq), -1)
    edge_node[has_node] = np.arange(has_node.sum())
    nodes = [gap_pt[has_node]]
    kinds = [np.full(int(has_node.sum()), NodeKind.GAP, dtype=np.int8)]
    n_v = int(has_node.sum())

    # -- centroid nodes -----------------------------------------------------------------
    cen = points[simplices].mean(axis=1)
    cen_ok = zones.point_clearance(cen) >= 0 if len(zones) else np.ones(len(cen), bool)
    cen_node = np.full(len(simplices), -1)
    cen_node[cen_ok] = n_v + np.arange(cen_ok.sum())
    nodes.append(cen[cen_ok])
    kinds.append(np.full(int(cen_ok.sum()), NodeKind.CENTROID, dtype=np.int8))
    n_v += int(cen_ok.sum())

    # Candidate connections: all pairs of the (up to four) nodes of each triangle.
    tri_nodes = np.column_stack([edge_node[inv], cen_node])  # (T, 4)
    src_l, dst_l = [], []
    for a in range(4):
        for b in range(a + 1, 4):
            ok = (tri_nodes[:, a] >= 0) & (tri_nodes[:, b] >= 0)
            src_l.append(tri_nodes[ok, a])
            dst_l.append(tri_nodes[ok, b])
    core = np.vstack(nodes)
    cand = np.sort(np.column_stack([np.concatenate(src_l), np.concatenate(dst_l)]), axis=1)
    cand = np.unique(cand, axis=0) if len(cand) else cand.reshape(0, 2)
    s, t, clr = _visible_pairs(zones, core, cand[:, 0], cand[:, 1])
    edge_src, edge_dst, edge_clr = [s], [t], [clr]

    # -- approach rings around goals ------------------------------------------------------
    goals = sc.goal_positions
    all_nodes = [core]
    all_kinds = list(kinds)
    ring_of_goal: list[np.ndarray] = []
    legs_of_goal: list[ZoneSet] = []
    for gi, g in enumerate(sc.goals):
        dist = max(opt.approach_distance * g.arrival_radius, 20.0)
        ang = 2 * np.pi * np.arange(opt.approach_bearings) / opt.approach_bearings
        unit = np.column_stack([np.cos(ang), np.sin(ang)])
        legs = zones  # what the approach legs keep clear of
        if len(zones) and zones.point_clearance(goals[gi])[0] < 0:  # closer than the margin
            legs = _room_zones(zones, goals[gi], r_drone, r_drone + opt.margin)

        def free(ring: np.ndarray, gi: int = gi, legs: ZoneSet = legs) -> np.ndarray:
            """Which of the ring points ``ring`` are inside the world, clear of the zones,
            and joined to the goal by a leg clear of them."""
            ok = _inside(ring, bounds)
            if len(zones):
                ok &= zones.point_clearance(ring) >= 0
                ok &= legs.segment_clearance(np.repeat(goals[gi][None], len(ring), 0),
                                             ring) >= 0
            return ok

        ring = goals[gi] + dist * unit
        ok = free(ring)
        if opt.short_approaches and not ok.all():
            least = max(shortest_approach(g.arrival_radius), 0.25 * dist)
            for d in np.linspace(dist, least, _SHORT_STEPS)[1:] if least < dist else []:
                left = np.flatnonzero(~ok)  # the bearings still without a node
                if len(left) == 0:
                    break
                near = goals[gi] + d * unit[left]
                fits = free(near)
                ring[left[fits]] = near[fits]
                ok[left[fits]] = True
        legs_of_goal.append(legs)
        idx = n_v + np.arange(ok.sum())
        all_nodes.append(ring[ok])
        all_kinds.append(np.full(int(ok.sum()), NodeKind.APPROACH, dtype=np.int8))
        ring_of_goal.append(idx)
        n_v += int(ok.sum())
    nodes_arr = np.vstack(all_nodes)
    tree = cKDTree(nodes_arr[: len(core)]) if len(core) else None

    def nearest_visible_many(ps: np.ndarray, k: int,
                             pool: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """For each point of ``ps``, up to ``k`` nearest core nodes visible from it (searching
        its ``pool`` nearest) and their clearances: one tree query and one clearance test
        for all the points (exact, as for each point alone)."""
        if tree is None or len(ps) == 0:
            return [(np.zeros(0, np.int64), np.zeros(0)) for _ in range(len(ps))]
        _, found = tree.query(ps, k=min(pool, len(core)))
        found = np.asarray(found).reshape(len(ps), -1)
        a = np.repeat(ps, found.shape[1], axis=0)
        b = nodes_arr[found.ravel()]
        step = max(1, _CLEARANCE_BATCH // max(len(zones), 1))
        clr = np.concatenate([segment_clearance(a[i : i + step], b[i : i + step],
                                                zones.centers, zones.radii)
                              for i in range(0, len(a), step)]).reshape(found.shape)
        ok = clr >= 0
        return [(found[r][ok[r]][:k], clr[r][ok[r]][:k]) for r in range(len(ps))]

    def nearest_visible(p: np.ndarray, k: int, pool: int) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``k`` nearest core nodes visible from ``p`` (searching ``pool`` nearest)."""
        return nearest_visible_many(np.asarray(p, dtype=float)[None], k, pool)[0]

    # Ring nodes link to their neighbours on the ring and to nearby visible roadmap nodes.
    for idx in ring_of_goal:
        if len(idx) > 1:
            s, t, clr = _visible_pairs(zones, nodes_arr, idx, np.roll(idx, -1))
            edge_src.append(s)
            edge_dst.append(t)
            edge_clr.append(clr)
    all_ring = np.concatenate(ring_of_goal) if ring_of_goal else np.zeros(0, np.int64)
    for v, (nb, clr) in zip(all_ring.tolist(),
                            nearest_visible_many(nodes_arr[all_ring], opt.start_neighbours, 24),
                            strict=True):
        edge_src.append(np.full(len(nb), v))
        edge_dst.append(nb)
        edge_clr.append(clr)

    # -- goals: ring nodes plus nearest visible roadmap nodes ---------------------------------
    goal_nodes = n_v + np.arange(len(goals))
    n_v += len(goals)
    approach = []
    for gi in range(len(goals)):
        nb, clr = nearest_visible(goals[gi], opt.goal_neighbours + 4, 24)
        # A node almost on the goal gives no direction to approach from: leave it out.
        far = np.linalg.norm(nodes_arr[nb] - goals[gi], axis=1) >= 2.0 * sc.goals[gi].arrival_radius
        ring = ring_of_goal[gi]
        if len(ring) or far.any():
            nb, clr = nb[far], clr[far]
        # else no node gives a direction (a world small for the arrival radius): the nearest
        # still lead one drone, which arrives at the goal itself, and their slots clash
        # (assignment.slot_clashes), so the goal holds no more
        nb, clr = nb[: opt.goal_neighbours], clr[: opt.goal_neighbours]
        rclr = (
            legs_of_goal[gi].segment_clearance(np.repeat(goals[gi][None], len(ring), 0),
                                               nodes_arr[ring])
            if len(ring)
            else np.zeros(0)
        )
        adj = np.concatenate([ring, nb])
        approach.append(adj)
        edge_src.append(np.full(len(adj), goal_nodes[gi]))
        edge_dst.append(adj)
        edge_clr.append(np.concatenate([rclr, clr]))

    # -- starts: their triangle's nodes and their nearest visible nodes ------------------------
    starts = sc.starts
    start_nodes = n_v + np.arange(len(starts))
    n_v += len(starts)
    simplex = _containing_triangle(points, simplices, starts)
    first_near = nearest_visible_many(starts, opt.start_neighbours, 16)
    for i in range(len(starts)):
        cand_l = [first_near[i][0]]
        if simplex[i] >= 0:
            tn = tri_nodes[simplex[i]]
            cand_l.append(tn[tn >= 0])
        if len(all_ring):
            near = all_ring[np.linalg.norm(nodes_arr[all_ring] - starts[i], axis=1) < spacing]
            cand_l.append(near)
        c = np.unique(np.concatenate(cand_l).astype(np.int64))
        s, t, clr = _visible_pairs(
            zones, np.vstack([nodes_arr, starts[i][None]]), np.full(len(c), len(nodes_arr)), c
        )
        if len(t) == 0:  # nothing near is visible: look farther
            t, clr = nearest_visible(starts[i], opt.start_neighbours, 64)
        if len(t) == 0 and len(zones) and len(core):
            t, clr = _ways_out(zones, core, starts[i], float(sc.drones[i].radius),
                               r_drone + opt.margin, opt.start_neighbours)
        edge_src.append(np.full(len(t), start_nodes[i]))
        edge_dst.append(t)
        edge_clr.append(clr)

    nodes_all = np.vstack([nodes_arr, goals, starts])
    n_core = len(nodes_arr)
    bridges, parts = _bridges(zones, nodes_all, n_core, goal_nodes, start_nodes,
                              np.concatenate(edge_src), np.concatenate(edge_dst))
    if bridges is not None:
        edge_src.append(bridges[0])
        edge_dst.append(bridges[1])
        edge_clr.append(bridges[2])
    kind_all = np.concatenate(
        [*all_kinds, np.full(len(goals), NodeKind.GOAL, np.int8),
         np.full(len(starts), NodeKind.START, np.int8)]
    )
    edges = np.column_stack([np.concatenate(edge_src), np.concatenate(edge_dst)]).astype(np.int64)
    clr_all = np.concatenate(edge_clr)
    fits = np.full(len(edges), np.inf)
    graph = _Graph(nodes_all, kind_all, edges, n_core, goal_nodes, start_nodes)
    if parts.cut and len(zones):
        # no node of a cut-off part sees another part: waypoints through free space
        graph = graph.with_passage(*_passages(zones, nodes_arr, parts.part,
                                              parts.ways(parts.cut), bounds))
        links = graph.edges[len(edges):]
        clr_all = np.concatenate([clr_all, zones.segment_clearance(graph.nodes[links[:, 0]],
                                                                   graph.nodes[links[:, 1]])])
        fits = np.concatenate([fits, np.full(len(links), np.inf)])
    if parts.cut and len(zones) and float(sc.drone_radii.min()) < r_drone:
        graph, clr_all, fits = _narrow_passages(sc, opt.margin, zones, graph, clr_all, fits)
    nodes_all, kind_all, goal_nodes, start_nodes = (graph.nodes, graph.kind, graph.goal_nodes,
                                                    graph.start_nodes)
    edges = np.sort(graph.edges, axis=1)
    edges, first = np.unique(edges, axis=0, return_index=True)
    clr_all, fits = clr_all[first], fits[first]
    valid = edges[:, 0] != edges[:, 1]
    edges, clr_all, fits = edges[valid], clr_all[valid], fits[valid]
    length = np.linalg.norm(nodes_all[edges[:, 1]] - nodes_all[edges[:, 0]], axis=1)
    return Roadmap(
        nodes=nodes_all,
        kind=kind_all,
        edges=edges,
        length=length,
        clearance=clr_all,
        start_nodes=start_nodes,
        goal_nodes=goal_nodes,
        approach=tuple(approach),
        zones=zones,
        points=points,
        triangles=simplices,
        fits=fits,
        drone_radii=sc.drone_radii.copy(),
        margin=opt.margin,
        bearings=opt.approach_bearings,
    )
