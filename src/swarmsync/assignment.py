"""Stage 3: exact path-based assignment of drones to goals and approach directions
[paper: Eq. 1, 7-10].

The paper's cost is total path cost plus a *spread* term (goals covered) and a *force* term
(drones per goal).  We solve it exactly as a small mixed-integer program on HiGHS
through ``highspy`` (the relaxation by :class:`swarmsync.solvers.LinearRelaxation`, branch
and bound by :func:`swarmsync.solvers.solve_milp`):

* ``x[d, g, a]`` = 1 when drone ``d`` flies to goal ``g`` through approach slot ``a``;
* ``y[g, m]`` = 1 when goal ``g`` has at least ``m`` drones.

Every drone takes exactly one slot, every slot at most one drone (drones sharing a goal take
distinct approach nodes), and two slots of one goal whose arrival points would be too close
(closer than the drones' separation, or bearings closer than ``min_approach_angle``) are
never both used: one row per maximal clique of clashing slots, at most one of them used.
Slots of two goals clash too when the ends of their approach legs run side by side closer
than a separation (:func:`leg_conflicts`: goals a few dozen metres apart whose rings face
each other; at 256 drones two such legs, 6.3 m apart and flown in the same last seconds,
made the trajectory program infeasible); goals joined by such clashes share their cliques.
With those rows the linear relaxation is solved first; its optimum is integral on most
scenarios measured, and is then the program's (64 drones: 0.09 s instead of 0.40 s of
branch and bound, 256 drones: 2.8 s instead of 8.6 s).  Odd cycles of clashes can leave it
fractional (of 256-drone seeds 0-13, six, on HiGHS's default pricing; of 64-drone seeds
0-39, four).  Where it then puts more drones at a goal, or at a set of goals joined by
clashes, than its slots hold (half a drone on each slot of a cycle), those capacities
become rows and the relaxation is solved again from its last basis
(:func:`_cut_capacities`; 256 drones seed 1: integral in 0.14 s instead of 7.9 s of branch
and bound over the whole program).  Cycles through goals
that hold their counts can leave it fractional still (the 64-drone benchmark: 63
fractional variables): branch and bound over those drones alone, the others kept, settles
it when its objective is within the optimality gap of the relaxation's (0.06-0.09 s
instead of 1.9 s over the whole program); otherwise branch and bound runs over everything,
from that program's optimum and with HiGHS's own settings (directly, where more than half
the drones are fractional).  A program with more non-zeros in its rows of clashing slots
than ``program_entries`` is not solved (:class:`AssignmentOptions`).
The objective is
``sum c x - sum_g sum_m value_m y[g, m]`` with
``value_1`` large when there are fewer drones than goals (spread: cover as many goals as
possible; with at least as many drones as goals every goal is covered by constraint) and
``value_m = force / m`` for ``m >= 2``: each extra drone at a goal is worth less than the
previous one, so extra drones spread over goals unless paths say otherwise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix, csc_matrix, csr_matrix, vstack
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from swarmsync._checks import check, real, whole
from swarmsync.errors import InfeasiblePlanError, NoPathError, listed
from swarmsync.geometry import ZoneSet, segment_distance
from swarmsync.roadmap import MAX_MARGIN, NodeKind, Roadmap, free_raster, shortest_approach
from swarmsync.scenario import Scenario
from swarmsync.search import PathTable
from swarmsync.solvers import LinearRelaxation, MilpSolution, solve_milp

__all__ = [
    "Assignment",
    "AssignmentOptions",
    "RadiusClashes",
    "assign",
    "assign_goals",
    "assignment_objective",
    "fleet_capacity",
    "leg_conflicts",
    "radius_clashes",
    "slot_clashes",
    "slot_conflicts",
]


@dataclass(frozen=True)
class AssignmentOptions:
    """Settings of the assignment.

    Attributes
    ----------
    force_weight:
        Value of a second drone at a goal, as a fraction of the median path cost, from 0 to
        10; the m-th drone is worth ``force_weight * median / (m - 1)`` (diminishing).
    min_approach_angle:
        Least angle [deg] between the approach bearings of drones sharing a goal, from 0 to
        180 (the planner's must be at least the verifier's).
    separation_margin:
        Extra distance [m] between arrival points beyond ``r_i + r_j``, from 0 to
        :data:`~swarmsync.roadmap.MAX_MARGIN`.
    leg_tail:
        Length [m] of the last stretch of an approach leg, outside the arrival ring, that
        may not come within ``2 max r + separation_margin`` of another goal's used leg (all
        drones fly that stretch in the same last seconds; ``r_i + r_j +
        separation_margin`` where a fleet of several radii does not fit so,
        :func:`assign_goals`); finite, >= 0.
    tie_share:
        Orders of equal path cost (drones whose paths join at one node) are told apart by
        the squared distances from starts to approach nodes, weighted so that they add at
        most this share of the median path cost to the objective; 0 leaves such ties to the
        solver.  At most 0.01: a tie-break must not outweigh differences of path cost.
    pairwise_drones:
        Fleets of several radii and of at most this many drones (an integer >= 0) that do
        not fit at the goals spaced for two of their largest drones are assigned again
        spaced by each pair's radii (:func:`assign_goals`).  That program is larger and
        its relaxation weaker: 12 drones of 7 radii at three goals of 72 approaches took
        34 s (``benchmarks/random_worlds.py 600 104``, world 378), and 64 drones of two
        radii at five goals 320 s, though most fleets of up to 12 drones take well under
        a second.
    pairwise_rows:
        Most rows (an integer >= 0) of that program: a larger one is not solved, and the
        fleet is refused as it would be without it, saying so.  12 drones of 7 radii at
        three goals of 72 approaches, two of them with arrival radii of 0.8 and 1.8 m, gave
        277,800 rows (``random_worlds.py 600 109``, world 277), on which HiGHS's presolve,
        which no time limit stops, ran for minutes; the largest in ``random_worlds.py
        600 104`` had 80,318 (3.1 s), and world 378's 64,957 took 32 s.
    program_entries:
        Most non-zeros (an integer >= 0) in the rows of clashing slots of the program spaced
        for two of the fleet's largest drones: a larger one is not solved, and the fleet is
        refused, saying so.  Those rows are few (the 256-drone benchmark has 570 cliques)
        unless goals near each other clash in many ways: their clashes' maximal cliques are
        rows.  28 drones at 11 goals of 72 approaches, eight of them 10 m rings close
        together (``random_worlds.py 300 122 --drones 13-40 --goals 4-12``, world 11), gave
        110,223 rows and 2.8 million non-zeros, and 16 drones at 9 goals (``300 125``,
        world 106) 32,464 rows and 1.3 million: on each HiGHS's presolve ran for over
        15 and over 3 minutes.  The largest pairwise programs of ``random_worlds.py 600
        104``, solved in 3-30 s, have about 160,000.
    """

    force_weight: float = 0.3
    min_approach_angle: float = 20.0
    separation_margin: float = 1.0
    tie_share: float = 1e-6
    leg_tail: float = 30.0
    pairwise_drones: int = 16
    pairwise_rows: int = 150_000
    program_entries: int = 400_000

    def __post_init__(self) -> None:
        check(self, force_weight=real(0.0, 10.0), min_approach_angle=real(0.0, 180.0),
              separation_margin=real(0.0, MAX_MARGIN), tie_share=real(0.0, 0.01),
              leg_tail=real(0.0), pairwise_drones=whole(0), pairwise_rows=whole(0),
              program_entries=whole(0))


@dataclass(frozen=True)
class Assignment:
    """Which goal and approach slot each drone takes.

    Attributes
    ----------
    goal:
        (N,) goal index of each drone.
    slot:
        (N,) approach-slot index of each drone (index into ``Roadmap.approach[goal]``).
    cost:
        (N,) path cost of each drone's choice [m].
    objective:
        Optimal objective value.
    """

    goal: np.ndarray
    slot: np.ndarray
    cost: np.ndarray
    objective: float

    def drones_at(self, g: int) -> np.ndarray:
        return np.flatnonzero(self.goal == g)


def slot_conflicts(
    bearings: np.ndarray, arrival_radius: float, separation: float, min_angle_deg: float
) -> list[tuple[int, int]]:
    """Pairs of approach slots of one goal that two drones may not use together.

    Parameters
    ----------
    bearings:
        (A,) approach bearings [rad] from the goal.
    arrival_radius:
        Radius [m] of the arrival ring.
    separation:
        Least distance [m] between two arrival points.
    """
    a, b = np.triu_indices(len(bearings), k=1)
    dth = np.abs((bearings[a] - bearings[b] + np.pi) % (2 * np.pi) - np.pi)
    chord = 2.0 * arrival_radius * np.sin(dth / 2.0)
    clash = (chord < separation) | (np.degrees(dth) < min_angle_deg)
    return list(zip(a[clash].tolist(), b[clash].tolist(), strict=True))


def leg_conflicts(sc: Scenario, rm: Roadmap, separation: float,
                  tail: float) -> list[tuple[int, int, int, int]]:
    """Pairs of approach slots of two different goals, ``(g, a, h, b)``, whose approach legs
    come within ``separation`` [m] of each other near their goals.

    Every drone flies the end of its approach leg in the same last seconds of the flight
    (the arrival is synchronised, and the last states are pinned), so two such stretches
    that run side by side closer than two drones' separation leave no room to pass, whatever
    the schedule: goals a few dozen metres apart whose rings face each other.  The stretch
    of a slot is its leg from the goal out to ``arrival_radius + tail`` (or to the approach
    node, if nearer), which covers the arrival point whether the goal holds one drone (at
    its centre) or several (on its ring).
    """
    owner, slot, near, far = [], [], [], []
    for g, goal in enumerate(sc.goals):
        gp = np.asarray(goal.position, dtype=float)
        app = rm.nodes[rm.approach[g]] - gp
        length = np.linalg.norm(app, axis=1)
        unit = app / np.maximum(length, 1e-12)[:, None]
        reach = np.minimum(length, goal.arrival_radius + tail)
        owner.append(np.full(len(app), g))
        slot.append(np.arange(len(app)))
        near.append(np.repeat(gp[None], len(app), axis=0))
        far.append(gp + unit * reach[:, None])
    if not owner:
        return []
    g_of, a_of = np.concatenate(owner), np.concatenate(slot)
    p0, p1 = np.vstack(near), np.vstack(far)
    # candidates: stretches whose bounding discs come within the separation
    mid, half = 0.5 * (p0 + p1), 0.5 * np.linalg.norm(p1 - p0, axis=1)
    pairs = cKDTree(mid).query_pairs(2.0 * float(half.max(initial=0.0)) + separation,
                                     output_type="ndarray")
    if len(pairs) == 0:
        return []
    i, j = pairs[:, 0], pairs[:, 1]
    keep = g_of[i] != g_of[j]
    i, j = i[keep], j[keep]
    close = segment_distance(p0[i], p1[i], p0[j], p1[j]) < separation
    i, j = i[close], j[close]
    return sorted((int(g_of[x]), int(a_of[x]), int(g_of[y]), int(a_of[y])) for x, y in
                  zip(i, j, strict=True))


def _values(n_drones: int, n_goals: int, cap: int, force: float) -> np.ndarray:
    """value[m-1] of having at least m drones at a goal, m = 1..cap."""
    v = np.zeros(cap)
    if cap:
        v[0] = 0.0 if n_drones >= n_goals else 1e3 * max(force, 1.0) * n_drones
        m = np.arange(2, cap + 1)
        v[1:] = force / (m - 1)
    return v


def assignment_objective(
    cost: list[np.ndarray], goal: np.ndarray, slot: np.ndarray, force: float
) -> float:
    """Objective of a given assignment (same formula as :func:`assign`), for testing."""
    n = len(goal)
    total = float(sum(cost[g][d, a] for d, (g, a) in enumerate(zip(goal, slot, strict=True))))
    for g in range(len(cost)):
        m = int(np.sum(goal == g))
        v = _values(n, len(cost), max(m, 1), force)
        total -= float(v[:m].sum())
    return total


@dataclass(frozen=True)
class RadiusClashes:
    """Clashes that depend on the radii of the two drones (a fleet of several radii).

    Attributes
    ----------
    of:
        (N,) each drone's class: the index of its radius among the fleet's distinct radii,
        smallest first.
    clashes:
        Per pair of classes ``(c, e)``, ``c <= e``: the slot pairs per goal and between
        goals (as :func:`slot_clashes` gives them) that a drone of class ``c`` and one of
        class ``e`` may not use together, whichever takes which.
    """

    of: np.ndarray
    clashes: dict[tuple[int, int], tuple[list[list[tuple[int, int]]],
                                         list[tuple[int, int, int, int]]]]


def radius_clashes(sc: Scenario, rm: Roadmap,
                   options: AssignmentOptions | None = None) -> RadiusClashes:
    """The slot clashes of each pair of the fleet's radii ``r, s``: arrival points (and the
    ends of approach legs of goals near each other) ``r + s + separation_margin`` apart,
    where :func:`slot_clashes` spaces every pair for two of the largest drones."""
    opt = options or AssignmentOptions()
    radii, of = np.unique(sc.drone_radii, return_inverse=True)
    clashes = {(c, e): slot_clashes(sc, rm, opt, float(radii[c] + radii[e])
                                    + opt.separation_margin)
               for c in range(len(radii)) for e in range(c, len(radii))}
    return RadiusClashes(of=of, clashes=clashes)


def assign(
    cost: list[np.ndarray],
    conflicts: list[list[tuple[int, int]]],
    force: float,
    ties: list[np.ndarray] | None = None,
    tie_share: float = 1e-6,
    cross: list[tuple[int, int, int, int]] | None = None,
    time_limit: float = math.inf,
    radii: RadiusClashes | None = None,
    max_rows: float = math.inf,
    max_entries: float = math.inf,
) -> Assignment:
    """Solve the assignment MILP exactly (its relaxation first, branch and bound if that is
    fractional).

    Parameters
    ----------
    cost:
        Per goal g, an (N, A_g) array of path costs; ``inf`` marks unreachable slots.
    conflicts:
        Per goal, the slot pairs that may not both be used.
    force:
        Value [m] of a second drone at a goal (the m-th is worth ``force / (m - 1)``).
    ties:
        Optional per goal (N, A_g) non-negative costs that only break ties: scaled so that
        their sum over the fleet is at most ``tie_share`` of the median path cost, they
        move the objective by no more than that.  ``objective`` is without them.
    cross:
        Pairs of slots of two goals, ``(g, a, h, b)``, that may not both be used.
    time_limit:
        Seconds [s] HiGHS may take in all; it stops there (``inf``: no limit).
    radii:
        Clashes that depend on which drones take the two slots, besides ``conflicts`` and
        ``cross`` (which then hold whoever takes them): for each class of drones ``c`` a
        column per slot counts the class's drones there, ``v[c, s]``; a row per maximal
        clique of the class's clashes with itself bounds their sum by 1, and a row per
        clashing pair of slots of two classes, ``v[c, s] + v[e, t] <= 1``, both ways.
    max_rows:
        Most rows of the program; a larger one is not solved (``constraint="size"``), and
        its building stops where it passes them.
    max_entries:
        Most non-zeros of its rows of clashing slots (cliques and pairs), likewise.

    Raises
    ------
    InfeasiblePlanError
        When no assignment meets the constraints (e.g. more drones than slots); or, with
        ``constraint="time_budget"``, when HiGHS reached ``time_limit`` first; with
        ``constraint="size"``, when the program has more than ``max_rows`` rows or more
        than ``max_entries`` non-zeros in its rows of clashing slots.
    """
    deadline = time.perf_counter() + time_limit
    n = cost[0].shape[0]
    n_goals = len(cost)
    # x variables over finite (d, g, a) only.
    xd, xg, xa, xc = [], [], [], []
    for g, c in enumerate(cost):
        dd, aa = np.nonzero(np.isfinite(c))
        xd.append(dd)
        xg.append(np.full(len(dd), g))
        xa.append(aa)
        xc.append(c[dd, aa])
    xd_a, xg_a, xa_a = np.concatenate(xd), np.concatenate(xg), np.concatenate(xa)
    xc_a = np.concatenate(xc)
    primary = xc_a.copy()
    if ties is not None:
        xt = np.concatenate([t[np.isfinite(c)] for t, c in zip(ties, cost, strict=True)])
        top = float(xt.max(initial=0.0))
        if top > 0:
            xc_a = xc_a + xt * (tie_share * float(np.median(primary)) / (n * top))
    nx = len(xd_a)
    caps = [min(n, c.shape[1]) for c in cost]
    y_off = np.cumsum([0, *caps])[:-1] + nx
    ny = int(sum(caps))
    nv = nx + ny
    obj = np.concatenate([xc_a, np.zeros(ny)])
    for g in range(n_goals):
        obj[y_off[g] : y_off[g] + caps[g]] = -_values(n, n_goals, caps[g], force)

    rows, cols, vals, lo, hi = [], [], [], [], []
    r = 0
    entries = 0  # non-zeros of the rows of clashing slots (at most one of them used)

    def add(cidx: np.ndarray, cval: np.ndarray, lb: float, ub: float) -> None:
        nonlocal r, entries
        rows.append(np.full(len(cidx), r))
        cols.append(cidx)
        vals.append(cval)
        lo.append(lb)
        hi.append(ub)
        r += 1
        if lb == -np.inf and ub == 1.0:
            entries += len(cidx)
        # (stopped where it passes, not built in full to be dropped)
        if r > max_rows:
            raise InfeasiblePlanError(f"the assignment's program reached {r:,} rows, more "
                                      f"than {max_rows:,.0f}", stage="assignment",
                                      constraint="size")
        if entries > max_entries:
            raise InfeasiblePlanError(f"the assignment's rows of clashing slots reached "
                                      f"{entries:,} non-zeros, more than {max_entries:,.0f}",
                                      stage="assignment", constraint="size")

    order = np.argsort(xd_a, kind="stable")
    bounds_d = np.searchsorted(xd_a[order], np.arange(n + 1))
    for d in range(n):  # each drone exactly one slot
        sel = order[bounds_d[d] : bounds_d[d + 1]]
        add(sel, np.ones(len(sel)), 1.0, 1.0)
    # Slot use u[g, a] = sum_d x[d, g, a] in [0, 1]: each slot holds at most one drone, and
    # the count and conflict rows then read u, not every drone's x (far fewer non-zeros).
    max_a = max(c.shape[1] for c in cost)
    key = xg_a * max_a + xa_a
    slot_keys, slot_of = np.unique(key, return_inverse=True)
    u_off = nv
    nv += len(slot_keys)
    obj = np.concatenate([obj, np.zeros(len(slot_keys))])
    by_slot = np.argsort(slot_of, kind="stable")
    bounds_s = np.searchsorted(slot_of[by_slot], np.arange(len(slot_keys) + 1))
    for s_i in range(len(slot_keys)):
        sel = by_slot[bounds_s[s_i] : bounds_s[s_i + 1]]
        add(np.append(sel, u_off + s_i), np.append(np.ones(len(sel)), -1.0), 0.0, 0.0)
    u_index = {int(k): u_off + i for i, k in enumerate(slot_keys)}
    uses: list[np.ndarray] = []  # each goal's slot-use columns
    for g in range(n_goals):
        us = np.array([u_index[k] for k in (g * max_a + np.arange(cost[g].shape[1]))
                       if k in u_index], dtype=np.int64)
        uses.append(us)
        ys = y_off[g] + np.arange(caps[g])
        add(np.concatenate([us, ys]), np.concatenate([np.ones(len(us)), -np.ones(len(ys))]),
            0.0, 0.0)
        for level in range(caps[g] - 1):  # y[g, m] >= y[g, m + 1]
            add(np.array([ys[level], ys[level + 1]]), np.array([1.0, -1.0]), 0.0, np.inf)
        if n >= n_goals and caps[g]:  # spread: every goal gets a drone
            add(np.array([ys[0]]), np.array([1.0]), 1.0, 1.0)
    # clashes: within a goal, and between legs of goals near each other; one row per
    # maximal clique of the clash graph of each set of goals that clashes join (the sets
    # by union-find, in the order of their roots: the row order decides HiGHS's ties)
    joined = list(range(n_goals))

    def root(g: int) -> int:
        while joined[g] != g:
            joined[g] = joined[joined[g]]
            g = joined[g]
        return g

    for g, _, h, _ in cross or []:
        joined[root(g)] = root(h)
    clashes: dict[int, list[tuple[int, int]]] = {}
    present: dict[int, list[int]] = {}
    for g in range(n_goals):
        top = root(g)
        clashes.setdefault(top, []).extend((g * max_a + a, g * max_a + b) for a, b in conflicts[g])
        present.setdefault(top, []).extend(g * max_a + a for a in range(cost[g].shape[1])
                                           if g * max_a + a in u_index)
    for g, a, h, b in cross or []:
        clashes[root(g)].append((g * max_a + a, h * max_a + b))
    for top in sorted(clashes):
        for clique in _cliques(present[top], clashes[top]):
            if len(clique) > 1:
                add(np.array([u_index[k] for k in clique]), np.ones(len(clique)), -np.inf, 1.0)
    if radii is not None:
        # v[c, s]: the drones of class c on slot s
        class_key = radii.of[xd_a] * len(slot_keys) + slot_of
        v_keys, v_of = np.unique(class_key, return_inverse=True)
        by_v = np.argsort(v_of, kind="stable")
        bounds_v = np.searchsorted(v_of[by_v], np.arange(len(v_keys) + 1))
        column: dict[tuple[int, int], int] = {}
        for i, k in enumerate(v_keys.tolist()):
            sel = by_v[bounds_v[i] : bounds_v[i + 1]]
            column[k // len(slot_keys), int(slot_keys[k % len(slot_keys)])] = nv
            add(np.append(sel, nv), np.append(np.ones(len(sel)), -1.0), 0.0, 0.0)
            nv += 1
        obj = np.concatenate([obj, np.zeros(nv - len(obj))])
        for (one, other), (within, between) in sorted(radii.clashes.items()):
            pairs = [(g * max_a + a, g * max_a + b) for g in range(n_goals)
                     for a, b in within[g]] + [(g * max_a + a, h * max_a + b)
                                               for g, a, h, b in between]
            if one == other:  # a class among itself: a row per maximal clique
                mine = sorted(key for cls, key in column if cls == one)
                for clique in _cliques(mine, pairs):
                    if len(clique) > 1:
                        add(np.array([column[one, k] for k in clique]), np.ones(len(clique)),
                            -np.inf, 1.0)
                continue
            for k, m in pairs:
                for here, there in ((one, other), (other, one)):
                    if (here, k) in column and (there, m) in column:
                        add(np.array([column[here, k], column[there, m]]), np.ones(2),
                            -np.inf, 1.0)
    for g in range(n_goals):
        if n >= n_goals and caps[g] == 0:
            raise NoPathError(f"goal index {g} has no approach", goal=str(g))
    least = np.full(n, np.inf)
    np.minimum.at(least, xd_a, primary)
    program = _Program(obj, coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r, nv)
    ).tocsc(), np.array(lo), np.array(hi), _MIP_GAP * max(float(least.sum()), 1.0), deadline,
        time_limit)
    # The linear relaxation first: with a row per clique of clashing slots (not per pair) its
    # optimum is integral on most scenarios measured (paper, generated fleets of 16 to 256,
    # swap, ring, dense), and an integral optimum of a relaxation is the program's.  A
    # fractional one gets the capacity rows it breaks, then goes to branch and bound over its
    # fractional drones, then if need be over everything.
    relaxation = _relaxation(program)
    res = _in_time(relaxation.solve(program.deadline), program)
    if _fractional(res):  # the capacities it breaks
        members: dict[int, list[int]] = {}
        for g in range(n_goals):
            members.setdefault(root(g), []).append(g)
        sets = [goals for goals in members.values() if len(goals) > 1]  # joined by clashes
        program, res = _cut_capacities(program, relaxation, res, uses, sets, cost, conflicts,
                                       cross or [])
    start = None  # a feasible assignment, for the branch and bound over everything
    if _fractional(res):
        res, start = _round_fractional(program, res, xd_a, nx, n)
    if res.x is None or _fractional(res):
        res = _branch_and_bound(program, np.zeros(nv), np.ones(nv), start=start,
                                thorough=True)
    if res.x is None:
        raise InfeasiblePlanError(
            f"no assignment of drones to goals meets the constraints ({res.message})",
            stage="assignment",
            constraint="assignment",
        )
    x = np.round(res.x[:nx]).astype(bool)
    goal = np.full(n, -1)
    slot = np.full(n, -1)
    goal[xd_a[x]] = xg_a[x]
    slot[xd_a[x]] = xa_a[x]
    chosen = np.array([cost[goal[d]][d, slot[d]] for d in range(n)])
    value = res.objective - float((xc_a - primary) @ res.x[:nx])  # without the ties
    return Assignment(goal=goal, slot=slot, cost=chosen, objective=value)


#: Largest distance from 0 or 1 of a relaxed solution taken as integral.
_INTEGRAL = 1e-6


def _fractional(res: MilpSolution) -> bool:
    """Whether ``res`` is a solution with a variable off 0 and 1 (by more than
    :data:`_INTEGRAL`)."""
    return res.x is not None and bool(np.abs(res.x - np.round(res.x)).max() > _INTEGRAL)


#: Gap at which an assignment is taken as optimal, relative to the fleet's least path cost
#: (each drone's cheapest choice): branch and bound stops there.  Relative to the objective,
#: as HiGHS's default ``mip_rel_gap`` is, the gap grew with the value of goals covered: with
#: fewer drones than goals (that value is 1000 force N per goal) an assignment 10.8 m longer
#: than the best, within the gap of an objective of -193,078, was taken as optimal.
_MIP_GAP = 1e-4


@dataclass(frozen=True)
class _Program:
    """The assignment's program: minimise ``cost'v`` subject to ``lower <= rows v <= upper``
    and bounds on ``v``; branch and bound stops within ``gap`` of the optimum."""

    cost: np.ndarray
    rows: csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    gap: float  # absolute optimality gap of branch and bound
    deadline: float = math.inf  # (a time.perf_counter time) when HiGHS stops
    time_limit: float = math.inf  # the seconds that deadline gave, for the message


def _in_time(res: MilpSolution, program: _Program) -> MilpSolution:
    """``res``, unless HiGHS stopped at the program's deadline.

    Raises
    ------
    InfeasiblePlanError
        ``constraint="time_budget"``, when it did.
    """
    if res.status == "time_limit":
        raise InfeasiblePlanError(
            f"no assignment within the time limit of {program.time_limit:.3g} s "
            f"(HiGHS: {res.message})", stage="assignment", constraint="time_budget")
    return res


def _relaxation(program: _Program) -> LinearRelaxation:
    """The linear relaxation of ``program`` (every variable in ``[0, 1]``), to be solved by
    HiGHS's dual simplex method with presolve, pricing by Devex weights from
    :data:`_DEVEX_COLUMNS` columns (:class:`~swarmsync.solvers.LinearRelaxation`).

    Its optimum is rarely one vertex: drones whose paths join at a node can swap slots at no
    cost, below the simplex method's tolerances, so the pricing decides which optimal
    assignment comes back, and with it plans one by one (no better or worse on average over
    the samples measured: docs/method.md, section 7).  Small relaxations keep HiGHS's
    default pricing, which gives the plans of earlier releases and is as fast there.  Large
    ones take far fewer iterations with Devex, to the same objective: 256 drones 7,463
    instead of 20,963 (2.2 s against 3.3 s), 512 drones 14,445 instead of 74,289 (15.9 s
    against 34.4 s).  The measurements, and the other settings tried, are in BENCHMARKS.md
    (2026-12-17, third session).
    """
    n = len(program.cost)
    return LinearRelaxation(program.cost, program.rows, program.lower, program.upper,
                            np.zeros(n), np.ones(n), devex=n >= _DEVEX_COLUMNS)


#: Columns of the assignment's relaxation from which its simplex method prices by Devex
#: weights (:func:`_relaxation`): 128 drones to 28 goals have 53,820, 256 drones to 48 goals
#: 181,632.
_DEVEX_COLUMNS = 100_000


def _branch_and_bound(program: _Program, lb: np.ndarray, ub: np.ndarray, *,
                      start: np.ndarray | None = None, thorough: bool = False) -> MilpSolution:
    """``program`` with every variable integer within the bounds ``lb <= v <= ub``, by
    HiGHS's branch and bound to the program's gap, from the feasible solution ``start`` if
    given, with HiGHS's own settings if ``thorough``
    (:func:`~swarmsync.solvers.solve_milp`)."""
    return _in_time(solve_milp(program.cost, program.rows, program.lower, program.upper, lb,
                               ub, program.gap, program.deadline, start=start,
                               thorough=thorough), program)


def _cut_capacities(program: _Program, relaxation: LinearRelaxation, relaxed: MilpSolution,
                    uses: list[np.ndarray], sets: list[list[int]], cost: list[np.ndarray],
                    conflicts: list[list[tuple[int, int]]],
                    cross: list[tuple[int, int, int, int]]) -> tuple[_Program, MilpSolution]:
    """The relaxation tightened by the goals' capacities, where its solution breaks them:
    the program with those rows, and the relaxation's solution with them.

    The clique rows allow half a drone on every slot of an odd cycle of clashes: a goal whose
    15 slots clash with their neighbours holds 6 drones, but the relaxation put 6.5 there (256
    drones, seed 1).  No assignment uses more slots of a goal than the largest clash-free
    set of them (:func:`_capacity`), nor of a set of goals joined by clashes between goals
    (:func:`fleet_capacity` over the set): each broken count becomes a row, ``sum u <=
    capacity``, and the relaxation is solved again from its last basis
    (:class:`~swarmsync.solvers.LinearRelaxation`), for up to ``_CUT_ROUNDS`` rounds.  The rows
    hold for every assignment, so the program's optimum stays, and the relaxation's bound
    only rises.  There it made the relaxation integral: 0.14 s instead of 7.9 s of branch and
    bound (the small program's optimum was 215 above the relaxation's bound, beyond the gap,
    so the whole program went to branch and bound).

    The rows come before the small program, not only when it is no certificate: where it
    is one (256 drones seed 13, ``dense`` 64 drones seed 3) they give another optimal
    assignment, which plans as the other did or fails sooner (seed 13: no plan after 153 s
    instead of 1,556 s), and where it is not the small program's time is spent for nothing.
    """
    capacity: dict[tuple[int, ...], int] = {}

    def limit(goals: tuple[int, ...]) -> int:
        if goals not in capacity:
            if len(goals) == 1:
                g = goals[0]
                capacity[goals] = _capacity(cost[g].shape[1], conflicts[g])
            else:
                at = {g: i for i, g in enumerate(goals)}
                capacity[goals] = fleet_capacity(
                    [cost[g].shape[1] for g in goals], [conflicts[g] for g in goals],
                    [(at[g], a, at[h], b) for g, a, h, b in cross if g in at])
        return capacity[goals]

    cut: set[tuple[int, ...]] = set()
    candidates = [(g,) for g in range(len(uses))] + [tuple(s) for s in sets]
    for _ in range(_CUT_ROUNDS):
        if not _fractional(relaxed):
            break
        x = relaxed.x
        assert x is not None
        broken = []
        for goals in candidates:
            if goals in cut:
                continue
            cols = np.concatenate([uses[g] for g in goals])
            # slots used whole are clash-free (every clash is in a clique row): only a count
            # with fractions can break a capacity, so only those are worth computing
            if (len(cols) and np.abs(x[cols] - np.round(x[cols])).max() > _INTEGRAL
                    and x[cols].sum() > limit(goals) + _INTEGRAL):
                broken.append((goals, cols))
        if not broken:
            break
        cut.update(goals for goals, _ in broken)
        size = [len(c) for _, c in broken]
        rows = csr_matrix((np.ones(sum(size)), (np.repeat(np.arange(len(broken)), size),
                                                np.concatenate([c for _, c in broken]))),
                          shape=(len(broken), program.rows.shape[1]))
        upper = np.array([float(limit(goals)) for goals, _ in broken])
        lower = np.full(len(broken), -np.inf)
        relaxation.add_rows(rows, lower, upper)
        program = _Program(program.cost, vstack([program.rows, rows]).tocsc(),
                           np.concatenate([program.lower, lower]),
                           np.concatenate([program.upper, upper]), program.gap,
                           program.deadline, program.time_limit)
        relaxed = _in_time(relaxation.solve(program.deadline), program)
    return program, relaxed


#: Most rounds of capacity rows :func:`_cut_capacities` adds to a fractional relaxation.
_CUT_ROUNDS = 4


def _round_fractional(program: _Program, relaxed: MilpSolution, drone_of: np.ndarray,
                      nx: int, n_drones: int) -> tuple[MilpSolution, np.ndarray | None]:
    """The program's optimum from a fractional relaxed one, when a small program proves it,
    and a feasible solution of the program if one was found.

    The drones whose choices are all integral in the relaxation keep them, and branch and
    bound runs over the others only.  Its optimum is feasible for the whole program, and
    when its objective is within the program's gap of the relaxation's, a lower bound of
    the whole program's, it is as good a certificate as branch and bound on everything
    gives (which stops at the same gap); otherwise the relaxed result is
    returned unchanged with that optimum, from which the caller's branch and bound on
    everything starts.  At 64 drones the clash rows between goals leave 63 fractional
    variables (15 drones); the small program takes 0.08 s instead of 1.9 s over the whole
    program, to an assignment of the same objective (70,814.5, relaxation 70,812.4).

    Where more than half the drones' choices are fractional the small program is hardly
    smaller, and is not solved: 28 drones at six goals whose arrival rings overlap left 27
    fractional, and it took 110 s, to an optimum 69 above the relaxation's bound.
    """
    x = relaxed.x
    assert x is not None
    frac = np.abs(x[:nx] - np.round(x[:nx])) > _INTEGRAL
    fractional = np.unique(drone_of[frac])
    if 2 * len(fractional) > n_drones:
        return relaxed, None
    free = np.isin(drone_of, fractional)
    lo, hi = np.zeros(len(x)), np.ones(len(x))
    lo[:nx][~free] = hi[:nx][~free] = np.round(x[:nx][~free])
    res = _branch_and_bound(program, lo, hi)
    if res.x is None:
        return relaxed, None
    if res.objective > relaxed.objective + program.gap:
        return relaxed, res.x
    return res, None


def _cliques(slots: list[int], conflicts: list[tuple[int, int]]) -> list[tuple[int, ...]]:
    """The maximal cliques of the clash graph on ``slots`` (Bron-Kerbosch on bit sets, with
    Tomita's pivot: the vertex with the most candidates among its neighbours), each in
    ascending order.  Two goals 8 m apart with 72 approaches each have 5,184 maximal
    cliques; the first vertex as pivot took 6.4 s to list them, this one 0.2 s.

    "At most one slot of each clique" allows the same assignments as "never both of a
    clashing pair", but its linear relaxation is far tighter (pairs around an odd cycle of
    clashes allow half a drone on every slot; the clique rows do not).
    """
    index = {a: i for i, a in enumerate(slots)}
    near = [0] * len(slots)
    for a, b in conflicts:
        if a in index and b in index:
            near[index[a]] |= 1 << index[b]
            near[index[b]] |= 1 << index[a]
    out: list[tuple[int, ...]] = []

    def grow(chosen: int, cand: int, done: int) -> None:
        if not cand and not done:
            out.append(tuple(slots[i] for i in range(len(slots)) if chosen >> i & 1))
            return
        pivot, most, pool = 0, -1, cand | done
        while pool:
            u = pool.bit_length() - 1
            pool &= ~(1 << u)
            k = (cand & near[u]).bit_count()
            if k > most:
                pivot, most = u, k
        rest = cand & ~near[pivot]
        while rest:
            v = rest.bit_length() - 1
            bit = 1 << v
            grow(chosen | bit, cand & near[v], done & near[v])
            cand &= ~bit
            done |= bit
            rest &= ~bit

    grow(0, (1 << len(slots)) - 1, 0)
    return sorted(out)


def assign_goals(
    sc: Scenario, rm: Roadmap, table: PathTable, options: AssignmentOptions | None = None,
    time_limit: float = math.inf,
) -> Assignment:
    """Stage 3 on a scenario: build costs and conflicts from the roadmap and solve exactly,
    within ``time_limit`` seconds of HiGHS (:func:`assign`; ``inf``: no limit).

    Raises
    ------
    NoPathError
        When a drone reaches no goal, or (with at least as many drones as goals) a goal is
        reached by no drone; names them and the zones around.
    InfeasiblePlanError
        When the goals cannot hold the fleet (``constraint="capacity"``), or HiGHS reached
        ``time_limit`` (``constraint="time_budget"``).

    The clashes space every two arrival points (and legs) for two of the fleet's largest
    drones, ``2 max r + separation_margin`` apart (:func:`slot_clashes`).  Where a fleet of
    several radii does not fit so, the program is solved again with clashes for each pair
    of radii, ``r_i + r_j + separation_margin`` (:func:`radius_clashes`), which let small
    drones sit closer to each other and to large ones; only when that fails too is the
    fleet refused, with the first program's reasons.
    """
    opt = options or AssignmentOptions()
    deadline = time.perf_counter() + time_limit
    try:
        return _assign_spaced(sc, rm, table, opt, time_limit)
    except InfeasiblePlanError as e:
        if e.constraint != "capacity" or not _pairwise(sc, opt):
            raise
        try:
            found = _assign_by_radii(sc, rm, table, opt, deadline - time.perf_counter())
        except InfeasiblePlanError as big:
            if big.constraint != "size":
                raise
            # refused as without the program, and saying why it was not solved
            raise InfeasiblePlanError(
                f"{str(e).replace(_EVEN, '', 1)}; spaced by each pair's radii instead, "
                f"{big} (AssignmentOptions.pairwise_rows), so it was not solved",
                stage="assignment", constraint="capacity") from None
        if found is None:
            raise
        return found


#: How a refusal says that the program spaced by each pair's radii ran (and failed too).
_EVEN = ", even spaced by each pair's radii"


def _pairwise(sc: Scenario, opt: AssignmentOptions) -> bool:
    """Whether a fleet that does not fit spaced for its largest drones is assigned again
    spaced by each pair's radii: a fleet of several radii, of at most ``pairwise_drones``."""
    return len(np.unique(sc.drone_radii)) > 1 and len(sc.drones) <= opt.pairwise_drones


def _assign_by_radii(sc: Scenario, rm: Roadmap, table: PathTable, opt: AssignmentOptions,
                     time_limit: float) -> Assignment | None:
    """The assignment with clashes for each pair of the fleet's radii
    (:func:`radius_clashes`), or ``None`` when there is none: when the drones of some
    radius or larger would not fit even if they were all of that radius, or the program
    has no solution.

    Raises
    ------
    InfeasiblePlanError
        ``constraint="time_budget"``, when HiGHS reached ``time_limit``; ``"size"``, when
        the program has more than ``pairwise_rows`` rows.
    """
    cost = list(table.cost)
    n = len(sc.drones)
    radii = radius_clashes(sc, rm, opt)
    slots = [len(rm.approach[g]) for g in range(len(sc.goals))]
    for k in range(int(radii.of.max()) + 1):
        # the drones of class k or larger fit no more slots than ones of class k would
        within, between = radii.clashes[k, k]
        larger = int((radii.of >= k).sum())
        if fleet_capacity(slots, within, between, enough=larger,
                          cover=k == 0 and n >= len(sc.goals)) < larger:
            return None
    common, _ = slot_clashes(sc, rm, opt, separation=0.0)  # bearings, lone drones
    force, ties = _weights(sc, rm, cost, opt)
    try:
        return assign(cost, common, force, ties, opt.tie_share, [], max(time_limit, 0.0),
                      radii=radii, max_rows=opt.pairwise_rows)
    except InfeasiblePlanError as e:
        if e.constraint in ("time_budget", "size"):
            raise
        return None


def _weights(sc: Scenario, rm: Roadmap, cost: list[np.ndarray], opt: AssignmentOptions,
             ) -> tuple[float, list[np.ndarray]]:
    """The assignment's force [m] (``force_weight`` times the median path cost) and its
    tie-breaking costs: per goal, (N, A_g) squared distances [m^2] from the starts to the
    approach nodes.

    Drones whose best paths join at one roadmap node cost the same in any order from there
    on (at 64 drones whole clusters do).  Such ties go to the least sum of squared distances
    from starts to approach nodes: the order in which straight, synchronised flights keep
    apart (Turpin et al.'s CAPT), so fewer of the equal-cost paths cross.  That decides
    small programs; in a fleet the term is below the simplex method's tolerances, and the
    order among equal costs is the solver's (at 64 drones, neither HiGHS 1.12 nor 1.16
    returned the least one).  Re-matching the drones to the slots used by least path cost,
    then least squared distances (exact, Hungarian method) was tried: on 40 seeds of 64
    drones 35 first attempts instead of 32, but at 128 drones seeds 5 and 10 did not plan.
    """
    finite = np.concatenate([c[np.isfinite(c)] for c in cost])
    ties = [np.sum((sc.starts[:, None, :] - rm.nodes[rm.approach[g]][None]) ** 2, axis=2)
            for g in range(len(sc.goals))]
    return opt.force_weight * float(np.median(finite)), ties


def _assign_spaced(sc: Scenario, rm: Roadmap, table: PathTable, opt: AssignmentOptions,
                   time_limit: float) -> Assignment:
    """:func:`assign_goals` with the clashes of two of the fleet's largest drones, and its
    reasons when the goals cannot hold the fleet so."""
    cost = list(table.cost)
    reach = np.stack([np.isfinite(c).any(axis=1) for c in cost], axis=1)  # (N, G)
    if (~reach.any(axis=1)).any() or (len(sc.drones) >= len(sc.goals) and
                                      (~reach.any(axis=0)).any()):
        _raise_enclosure(sc, rm, reach)
    conflicts, cross = slot_clashes(sc, rm, opt)
    force, ties = _weights(sc, rm, cost, opt)
    slots = [len(rm.approach[g]) for g in range(len(sc.goals))]
    n = len(sc.drones)

    # goals whose approach nodes all lead lone drones (slot_clashes)
    lone = [g for g in range(len(sc.goals)) if len(rm.approach[g]) and _lone_slots(sc, rm, g).all()]

    def goal_capacities() -> list[int]:
        return [_capacity(slots[g], conflicts[g]) for g in range(len(sc.goals))]

    def held(caps: list[int]) -> str:
        return ", ".join(f"{goal.id} at most {c}" for goal, c in zip(sc.goals, caps, strict=True))

    def named(goals: list[int]) -> str:
        return (f"{', '.join(sc.goals[g].id for g in goals)} "
                f"({', '.join(f'goals[{g}]' for g in goals)})")

    clauses = []
    if lone:
        one = len(lone) == 1
        clauses.append(f"lower the arrival_radius of {named(lone)}: no roadmap node in sight of "
                       f"{'it is twice its' if one else 'them is twice their'} arrival_radius "
                       f"away, so {'it holds' if one else 'each holds'} one drone")
    cramped = [g for g in range(len(sc.goals)) if g not in lone and rm.lost_bearings(g)]
    if cramped:
        one = len(cramped) == 1
        clauses.append(f"move {named(cramped)} away from the world's edge and the zones near "
                       f"{'it' if one else 'them'}, or lower {'its' if one else 'their'} "
                       f"arrival_radius: approach points, 1.5 to 4 times that radius away, "
                       f"fit on only part of {'its' if one else 'their'} ring")
    advice = ("; ".join(clauses) + "; or add goals or use fewer drones" if clauses
              else "add goals, enlarge arrival_radius or use fewer drones")

    def clashing() -> str:
        pairs = sorted({(g, h) for g, _, h, _ in cross})
        named = ", ".join(f"{sc.goals[g].id}/{sc.goals[h].id}" for g, h in pairs[:4])
        return named + (f" and {len(pairs) - 4} more pairs" if len(pairs) > 4 else "")

    # (a fleet of several radii is refused only when it does not fit spaced by each pair's
    # radii either: assign_goals)
    mixed = _EVEN if _pairwise(sc, opt) else ""
    # with at least as many drones as goals, every goal gets one
    cover = n >= len(sc.goals)
    fleet = fleet_capacity(slots, conflicts, cross, enough=n, cover=cover)
    if fleet < n:
        # the goals cannot hold the fleet, whoever flies where: said before the program (at
        # 256 drones of the ``dense`` family its branch and bound took 12 s to fail; two
        # drones at two goals 8 m apart, 72 approaches each, took 3.5 s)
        alone = fleet_capacity(slots, conflicts, [])
        if alone < n:
            spaced = ("two of the fleet's largest drones" if len(np.unique(sc.drone_radii)) > 1
                      else "separation")
            why = (f"each goal holds only as many drones as it has approach directions spaced "
                   f"for {spaced} ({held(goal_capacities())}); {advice}")
        else:
            together = fleet_capacity(slots, conflicts, cross) if cover else fleet
            held_by = (f"together they hold at most {together}" if together < n
                       else f"with a drone at every goal they hold at most {fleet}" if fleet
                       else "not every goal can get a drone")
            why = (f"{held_by}, because the approach legs of goals near each other clash "
                   f"({clashing()}), although one by one they would hold {alone}; move those "
                   "goals apart, add goals elsewhere or use fewer drones")
        raise InfeasiblePlanError(f"the {n} drones do not fit at the goals{mixed}: {why}",
                                  stage="assignment", constraint="capacity")
    try:
        return assign(cost, conflicts, force, ties, opt.tie_share, cross, time_limit,
                      max_entries=opt.program_entries)
    except InfeasiblePlanError as e:
        if e.constraint == "time_budget":
            raise
        if e.constraint == "size":  # (its maximal cliques of clashing slots: goals near
            # each other join theirs, and the cliques of the union can number 100,000s)
            near = (f", from the clashes between approach legs of goals near each other "
                    f"({clashing()})" if cross else "")
            raise InfeasiblePlanError(
                f"the {n} drones were not assigned to the goals: {e} "
                f"(AssignmentOptions.program_entries), so its program was not solved{near}; "
                f"move those "
                f"goals apart, add goals elsewhere or use fewer drones",
                stage="assignment", constraint="size") from None
        caps = goal_capacities()
        stranded = _stranded(reach, caps)
        if stranded is not None:
            drones, goals = stranded
            one = len(goals) == 1
            why = (f"{listed([sc.drones[d].id for d in drones])} can reach only "
                   f"{listed([sc.goals[g].id for g in goals])}, which "
                   f"{'holds' if one else 'hold together'} at most "
                   f"{sum(caps[g] for g in goals)} ({held(caps)})")
            if not lone:
                advice = (f"add goals they can reach, enlarge the arrival_radius of "
                          f"{'that goal' if one else 'those goals'} or use fewer drones")
        else:
            spread = " and every goal given a drone" if n >= len(sc.goals) else ""
            why = (f"the goals hold {n} or more together ({held(caps)}), but not with every "
                   f"drone at a goal it can reach{spread}")
            if cross:
                why += (f", while the approach legs of goals near each other clash "
                        f"({clashing()})")
                if not lone:
                    advice = "move those goals apart, add goals elsewhere or use fewer drones"
        raise InfeasiblePlanError(
            f"the {n} drones do not fit at the goals they can reach{mixed}: {why}; {advice}",
            stage="assignment",
            constraint="capacity",
        ) from e


def _stranded(reach: np.ndarray, caps: list[int]) -> tuple[np.ndarray, list[int]] | None:
    """Drones that the goals they can reach cannot hold: for the set of goals that some
    drone reaches (``reach``: (N, G), fewest goals first), the drones that reach no other,
    when they are more than those goals hold (``caps``, per goal) -- the drones and the
    goals, or ``None`` when every such set holds its drones."""
    for goals in sorted({tuple(np.flatnonzero(row).tolist()) for row in reach}, key=len):
        others = np.ones(reach.shape[1], dtype=bool)
        others[list(goals)] = False
        inside = np.flatnonzero(~reach[:, others].any(axis=1))
        if len(inside) > sum(caps[g] for g in goals):
            return inside, list(goals)
    return None


def slot_clashes(sc: Scenario, rm: Roadmap, options: AssignmentOptions | None = None,
                 separation: float | None = None,
                 ) -> tuple[list[list[tuple[int, int]]], list[tuple[int, int, int, int]]]:
    """The approach slots that two drones may not use together: per goal
    (:func:`slot_conflicts`) and between goals (:func:`leg_conflicts`), for drones whose
    arrival points must be ``separation`` [m] apart (default: two of the fleet's largest,
    ``2 max r + separation_margin``).  Slots whose bearings are closer than
    ``min_approach_angle``, and those of a lone drone, clash at any separation."""
    opt = options or AssignmentOptions()
    sep = (2.0 * float(sc.drone_radii.max()) + opt.separation_margin if separation is None
           else separation)
    conflicts = []
    for g, goal in enumerate(sc.goals):
        app = rm.nodes[rm.approach[g]] - np.asarray(goal.position)
        bearings = np.arctan2(app[:, 1], app[:, 0])
        pairs = slot_conflicts(bearings, goal.arrival_radius, sep, opt.min_approach_angle)
        near = _lone_slots(sc, rm, g)
        if near.any():
            pairs = sorted(set(pairs) | {(a, b) for a in range(len(app))
                                         for b in range(a + 1, len(app)) if near[a] or near[b]})
        conflicts.append(pairs)
    return conflicts, leg_conflicts(sc, rm, sep, opt.leg_tail)


def _lone_slots(sc: Scenario, rm: Roadmap, g: int) -> np.ndarray:
    """Which approach slots of goal ``g`` lead a lone drone and no second one: nodes closer
    than twice its arrival radius (a goal has them only where no node is farther,
    :func:`~swarmsync.roadmap.build_roadmap`), other than ring nodes of short approaches
    (:func:`~swarmsync.roadmap.shortest_approach` away or farther), which give their
    bearing's direction."""
    goal = sc.goals[g]
    app = rm.approach[g]
    dist = np.linalg.norm(rm.nodes[app] - np.asarray(goal.position), axis=1)
    ring = ((rm.kind[app] == NodeKind.APPROACH)
            & (dist >= shortest_approach(goal.arrival_radius) * (1.0 - 1e-9)))
    return (dist < 2.0 * goal.arrival_radius) & ~ring


def fleet_capacity(slots: list[int], conflicts: list[list[tuple[int, int]]],
                   cross: list[tuple[int, int, int, int]], enough: int | None = None,
                   cover: bool = False) -> int:
    """Most drones the goals hold together: the largest set of approach slots no two of
    which clash, within a goal (``conflicts``, per goal) or between goals (``cross``, from
    :func:`leg_conflicts`); with ``cover``, the largest such set with a slot at every goal
    that has slots (0 when there is none: the clashes between goals leave some goal
    without a drone).

    Exact: per goal (:func:`_capacity`) without clashes between goals, else a small 0-1
    program (HiGHS; 36 ms for the 720 slots of 256 drones at 48 goals).  With ``enough``,
    the count returned may instead be any of at least ``enough`` when the goals hold that
    many: a greedy set of slots (with ``cover``, each goal's slot of fewest clashes first,
    then the others by their clashes) answers first when it is as large and covers every
    goal asked (0.1-1 ms from the paper to 256 drones).
    """
    first = np.concatenate([[0], np.cumsum(slots)]).astype(np.int64)
    pairs = np.array([(first[g] + a, first[g] + b) for g, c in enumerate(conflicts)
                      for a, b in c] + [(first[g] + a, first[h] + b) for g, a, h, b in cross],
                     dtype=np.int64).reshape(-1, 2)
    n = int(first[-1])
    cover = cover and bool(cross)  # (without clashes between goals every goal is covered)
    if enough is not None:
        # the slots with the fewest clashes first, each taken unless it clashes with one taken
        degree = np.bincount(pairs.ravel(), minlength=n)
        clash: list[list[int]] = [[] for _ in range(n)]
        for a, b in pairs.tolist():
            clash[a].append(b)
            clash[b].append(a)
        order = np.argsort(degree, kind="stable").tolist()
        if cover:
            goal_of = np.repeat(np.arange(len(slots)), slots)
            firsts: dict[int, int] = {}
            for v in order:
                firsts.setdefault(int(goal_of[v]), v)
            order = [*firsts.values(), *order]
        taken = [False] * n
        for v in order:
            if not taken[v] and not any(taken[w] for w in clash[v]):
                taken[v] = True
        held = sum(taken)
        if held >= enough and (not cover or all(any(taken[first[g]:first[g + 1]])
                                                for g in range(len(slots)) if slots[g])):
            return held
    if not cross:
        return sum(_capacity(k, c) for k, c in zip(slots, conflicts, strict=True))
    rows = csc_matrix((np.ones(2 * len(pairs)), (np.repeat(np.arange(len(pairs)), 2),
                                                 pairs.ravel())), shape=(len(pairs), n))
    lower, upper = np.full(len(pairs), -np.inf), np.ones(len(pairs))
    if cover:  # at least one slot of every goal that has slots
        used = [g for g in range(len(slots)) if slots[g]]
        each = csc_matrix((np.ones(sum(slots[g] for g in used)),
                           (np.repeat(np.arange(len(used)), [slots[g] for g in used]),
                            np.concatenate([np.arange(first[g], first[g + 1]) for g in used]))),
                          shape=(len(used), n))
        rows = vstack([rows, each]).tocsc()
        lower = np.concatenate([lower, np.ones(len(used))])
        upper = np.concatenate([upper, np.full(len(used), np.inf)])
    res = solve_milp(-np.ones(n), rows, lower, upper, np.zeros(n), np.ones(n), 0.5)
    if res.x is None:  # with cover: no set covers every goal; else not expected (taking no
        return 0 if cover and res.status == "infeasible" else n  # slot is feasible)
    return round(-res.objective)


def _capacity(n_slots: int, conflicts: list[tuple[int, int]]) -> int:
    """Most slots of one goal usable together: the largest conflict-free set (exact).

    Branching on the lowest free slot, with each set of free slots solved once: around a
    ring whose slots clash with their neighbours the sets met are a few runs of slots, so
    36 slots take a millisecond (15 s without the memory, which the capacity rows of a
    fractional relaxation would pay on every goal with many approaches).
    """
    clash = [0] * n_slots
    for a, b in conflicts:
        clash[a] |= 1 << b
        clash[b] |= 1 << a
    known: dict[int, int] = {0: 0}

    def best(free: int) -> int:
        # take the lowest free slot (dropping its clashes) or leave it
        if free not in known:
            low = (free & -free).bit_length() - 1
            rest = free & ~(1 << low)
            known[free] = max(1 + best(rest & ~clash[low]),
                              best(rest) if clash[low] & rest else 0)
        return known[free]

    return best((1 << n_slots) - 1)


def _open_to_a_start(sc: Scenario, rm: Roadmap, g: int) -> bool:
    """Whether free space joins the arrival area of goal ``g`` (its arrival radius) to some
    start, for the fleet's smallest drone: on a raster of the world
    (:func:`~swarmsync.roadmap.free_raster`, 8-connected) of the zones inflated by the
    smallest radius plus the margin.  Then a goal without approaches is not enclosed,
    whatever the roadmap's parts say: its approaches fell outside the world or in zones.
    """
    if len(rm.zones) == 0:
        return True
    shrink = float(sc.drone_radii.max() - sc.drone_radii.min())
    free, xs, ys = free_raster(ZoneSet(rm.zones.centers, rm.zones.radii - shrink), sc.bounds)
    label, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    goal, radius = sc.goal_positions[g], sc.goals[g].arrival_radius
    gx, gy = np.meshgrid(xs - goal[0], ys - goal[1], indexing="ij")
    near = set(np.unique(label[(gx**2 + gy**2 <= radius**2) & free]).tolist())
    x0, y0, x1, y1 = sc.bounds
    i = np.clip(((sc.starts[:, 0] - x0) / (x1 - x0) * len(xs)).astype(int), 0, len(xs) - 1)
    j = np.clip(((sc.starts[:, 1] - y0) / (y1 - y0) * len(ys)).astype(int), 0, len(ys) - 1)
    at = {int(v) for v in label[i, j] if v > 0}
    return bool(near & at)


def _raise_enclosure(sc: Scenario, rm: Roadmap, reach: np.ndarray) -> None:
    """Name what is walled in: a goal or a start, and the zones of the wall.

    The roadmap's connected components tell which: the largest component is the open world;
    a start or goal outside it is enclosed (for a start, in the graph of the edges that carry
    its drone, ``Roadmap.fits``).  The wall is every zone nearer to the enclosed point than
    the nearest node of the open world.
    """
    n_nodes = rm.n_nodes

    def components(radius: float | None) -> tuple[np.ndarray, int]:
        """Each node's component, of the edges that carry a drone of ``radius`` (``None``:
        every edge), and the largest component."""
        carry = None if radius is None else rm.usable(radius)
        e = rm.edges if carry is None else rm.edges[carry]
        adj = csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_nodes, n_nodes))
        _, lab = connected_components(adj, directed=False)
        return lab, int(np.bincount(lab).argmax())

    label, main = components(None)

    def wall(p: np.ndarray, label: np.ndarray = label, main: int = main) -> list[str]:
        if len(rm.zones) == 0:
            return []
        outside = rm.nodes[label == main]
        reach_d = float(np.min(np.linalg.norm(outside - p, axis=1))) if len(outside) else np.inf
        edge = np.linalg.norm(rm.zones.centers - p, axis=1) - rm.zones.radii
        idx = np.flatnonzero(edge < reach_d)
        idx = idx[np.argsort(edge[idx])][:10] if len(idx) else rm.zones.nearest_zones(p, 3)[0]
        return [sc.zone_id(int(i)) for i in sorted(idx)]

    def in_sight(p: np.ndarray) -> bool:  # of a node of the open world
        outside = rm.nodes[label == main]
        if len(rm.zones) == 0 or len(outside) == 0:
            return len(outside) > 0
        return bool((rm.zones.segment_clearance(np.repeat(p[None], len(outside), 0), outside)
                     >= 0).any())

    for g in range(len(sc.goals)):
        if (len(rm.approach[g]) == 0 and not reach[:, g].any()
                and (in_sight(sc.goal_positions[g]) or _open_to_a_start(sc, rm, g))):
            # no wall: the approach ring is outside the world or in zones, and every node in
            # sight of the goal is within twice its arrival radius (too close to give a
            # direction)
            radius = sc.goals[g].arrival_radius
            raise NoPathError(
                f"goal {sc.goals[g].id} has no approach direction: its approach points, at "
                f"least {2 * radius:g} m from it (twice its arrival_radius), all lie outside "
                f"the world, in zones or out of its sight; lower goals[{g}].arrival_radius "
                "or move the goal away from the world's edge and the zones near it",
                goal=sc.goals[g].id,
            )
        if label[rm.goal_nodes[g]] != main and not reach[:, g].any():
            zones = wall(sc.goal_positions[g])
            raise NoPathError(
                f"goal {sc.goals[g].id} is enclosed by zones {', '.join(zones)}: no drone can "
                "reach it through gaps wider than a drone; move the goal or shrink those zones",
                goal=sc.goals[g].id,
                zones=zones,
            )
    for d in range(len(sc.drones)):
        if not reach[d].any():
            zones = wall(sc.starts[d], *components(float(sc.drones[d].radius)))
            raise NoPathError(
                f"drone {sc.drones[d].id} is walled in by zones {', '.join(zones)}: no gap "
                f"wider than the drone with a {rm.margin:.3g} m margin on either side leads out; "
                "move its start or shrink those zones",
                drone=sc.drones[d].id,
                zones=zones,
            )
    for g in range(len(sc.goals)):
        if not reach[:, g].any():
            zones = wall(sc.goal_positions[g])
            raise NoPathError(
                f"goal {sc.goals[g].id} cannot be reached by any drone (zones near it: "
                f"{', '.join(zones)}); move the goal or shrink those zones",
                goal=sc.goals[g].id,
                zones=zones,
            )
