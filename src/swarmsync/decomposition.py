"""Stage 8, decomposed: solve the fleet as many small programs instead of one joint program.

The joint program (stage 8) couples drones only through their relative corridors, and the
cost is a sum over drones.  Two facts make most of that coupling unnecessary:

1. **Split corridors.**  A relative constraint ``n . (X_i,c - X_j,c) >= d`` on the control
   points ``c`` of one piece holds if drone ``i`` keeps ``n . X_i,c >= s_c + d / 2`` and drone
   ``j`` keeps ``n . X_j,c <= s_c - d / 2``, for any split ``s_c``.  Where the reference
   (initial) trajectories already meet the constraint, the split at the midpoint of their
   projections is met by both with equal room: each drone gets a fixed half-plane of its own,
   and the pair no longer needs to be planned together.
2. **Relaxation optimality.**  Each drone's initial trajectory is the optimum of its program
   without any relative constraints (on merged pieces of its own, see
   :func:`~swarmsync.trajopt.coarse_problem`: within a fraction of a percent of the optimum on
   the grid).  If it meets all its split half-planes, it is also the optimum of that program
   with them: such a drone needs no new solve at all.

So only the drones joined by constraints the reference *violates* (crossings, drones sharing
a goal) are re-planned, in groups: the connected components of the graph of violated
constraints.  Within a group every relative constraint stays joint (the exact RSFC, which is
less restrictive than a split); against drones outside the group the group gets the split
half-planes.  Groups are independent programs, and every pair of drones ends up constrained
either jointly or by two split half-planes: the safety argument of the joint program holds
unchanged, and the verifier checks the result as always.

3. **Windows in time.**  A violated constraint binds its two drones near its own piece.
   Groups are first re-planned only on the pieces around their violated constraints
   (:func:`coupled_windows`), with the rest of each flight kept at the reference and the
   window's edge states pinned to the reference's: programs of a few drones over a few
   pieces instead of whole flights (at 64 drones the largest program shrinks from 14 drones
   x 79 pieces to a fraction, for about 1-2 % more jerk).  Outside its windows a drone flies
   its reference, which meets its halves of every split and every constraint it does not
   violate.  A window program that fails takes in its close neighbours, then more pieces;
   if it still fails, the groups are re-planned over whole flights.

4. **Waves.**  Two windows can re-plan one drone on the same piece (one window's cells, the
   other's span).  They are not merged (at 256 drones merging snowballed into one program
   of 201 drones over the whole flight) but solved one after the other (:func:`waves`):
   each wave against the trajectories the waves before left.  A program keeps every
   constraint its reference meets (jointly inside, by an exact half-plane against a drone
   no other program of its wave moves there, by a midpoint split against one that another
   does), so whatever held before a wave holds after it; each breach is met jointly by the
   window that owns its cells, and waves before it leave it alone.

5. **Loose pairs inside a large program.**  Joint rows couple the drones' variables, and
   the factorisation of an interior-point step fills in with them, faster than linearly
   in the drones coupled at once: at 256 drones a window of 76 drones over 79 pieces with
   2,354 relative constraints takes 1.2 s per iteration, 0.1 s without them, while 128
   drones' windows of 32-41 drones over 160 pieces take 0.16 s.  In a program of at
   least ``loose_drones`` drones, the constraints its reference meets with ``loose`` [m]
   to spare or more are split at the midpoint (fact 1) like those against outside
   drones, and only the tighter ones stay joint (that window: 5.4 s instead of 39.7 s,
   0.008 % more jerk).  A split is a restriction (the 32-drone window at 128 drones is
   infeasible with its loose pairs split, and the 76-drone one when split from 2 m): a
   program that fails with its loose pairs split is solved again with all of them
   joint.

The split is a restriction of the joint program: a group program can be infeasible where the
joint one is not.  :func:`solve_decomposed` then returns ``None`` and the pipeline falls back
to the joint program.  Far constraints left out at first (``RelativeConstraints.split_far``)
come back lazily, as split half-planes on the re-planned drones that come close to them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from swarmsync.relative_corridors import RelativeConstraints
from swarmsync.solvers import PROOF_TIME_LIMIT, SolverOptions, linear_part_infeasible
from swarmsync.timing import TimeGrid
from swarmsync.trajopt import (
    HalfPlanes,
    TrajectoryProblem,
    TrajectoryQP,
    cones_near_limit,
    hold_pieces,
    jerk_reference,
    solve_trajectory_qp,
)

__all__ = [
    "Decomposition",
    "Window",
    "concat_constraints",
    "coupled_groups",
    "coupled_windows",
    "group_constraints",
    "solve_decomposed",
    "split_halfplanes",
    "subproblem",
    "waves",
    "window_problem",
]

#: Drones re-planned in one program, and its pieces ``(first, stop)``.
_Unit = tuple[list[int], tuple[int, int]]

#: Solves independent built programs; returns each one's control points (``None``: failed).
Solver = Callable[[list[TrajectoryQP]], "list[np.ndarray | None]"]


@dataclass(frozen=True)
class Decomposition:
    """How a decomposed solve went.

    Attributes
    ----------
    groups:
        Drone indices of each group that was re-planned jointly (largest first).
    split:
        Split half-planes imposed on re-planned drones.
    lazy_added:
        Far constraints brought back because a re-planned drone came close to them.
    programs:
        Programs solved (one per group and lazy round).
    largest:
        ``(variables, rows)`` of the largest program solved, ``(0, 0)`` if none was needed.
    fallback:
        Whether a group program was infeasible and the joint program was solved instead.
    failed:
        The group whose program failed, if one did.
    proven_infeasible:
        Whether that group's own constraints were proven infeasible (so that the joint
        program is infeasible too and need not be tried).
    windows:
        Time windows the groups were re-planned in (0: over the whole flight).
    """

    groups: list[list[int]]
    split: int
    lazy_added: int
    programs: int
    largest: tuple[int, int]
    fallback: bool = False
    failed: list[int] | None = None
    proven_infeasible: bool = False
    windows: int = 0

    def summary(self) -> dict[str, object]:
        """A JSON-ready summary (for ``Plan.stats``)."""
        return {"groups": sorted((len(g) for g in self.groups), reverse=True),
                "split_halfplanes": self.split, "lazy_added": self.lazy_added,
                "programs": self.programs, "largest": list(self.largest),
                "windows": self.windows, "fallback_to_joint": self.fallback}


def subproblem(prob: TrajectoryProblem, drones: np.ndarray | list[int]) -> TrajectoryProblem:
    """The trajectory problem of a subset of the fleet, normalised like the whole fleet's."""
    d = np.asarray(drones, dtype=np.int64)
    grid = TimeGrid(prob.grid.arrival_time, prob.grid.breaks, prob.grid.segment[d])
    final = None if prob.final_piece is None else prob.final_piece[d]
    ref = prob.jerk_reference if prob.jerk_reference is not None else jerk_reference(prob)
    return replace(prob, starts=prob.starts[d], arrivals=prob.arrivals[d], grid=grid,
                   corridors=[prob.corridors[int(i)] for i in d], final_piece=final,
                   jerk_reference=ref, pace=None if prob.pace is None else prob.pace[d])


def window_problem(prob: TrajectoryProblem, drones: list[int], first: int, stop: int,
                   reference: np.ndarray) -> TrajectoryProblem:
    """The problem of ``drones`` on pieces ``first .. stop - 1`` only, the rest of their
    flights kept at ``reference`` (N, K, n + 1, 2): the window's edge states (position,
    velocity, acceleration) are pinned to the reference's there, so that the flight stays
    C2 where the window meets the untouched pieces."""
    sub = subproblem(prob, drones)
    k_pc = prob.grid.n_pieces
    if (first, stop) == (0, k_pc):
        return sub
    d = np.asarray(drones, dtype=np.int64)
    grid = TimeGrid(prob.grid.arrival_time, prob.grid.breaks[first : stop + 1],
                    sub.grid.segment[:, first:stop])
    return replace(
        sub, grid=grid,
        first_points=reference[d, first, :3] if first > 0 else None,
        last_points=reference[d, stop - 1, -3:] if stop < k_pc else None,
        final_piece=sub.final_piece if stop == k_pc else None,
        pace=None if sub.pace is None else sub.pace[:, first:stop],
    )


@dataclass(frozen=True)
class Window:
    """Drones re-planned together on pieces ``first .. stop - 1`` (the rest of their flights
    keep the reference).  ``cells`` are the (drone, piece) pairs of its breaches and their
    pads: the (C, 2) cells that make it a window."""

    drones: list[int]
    first: int
    stop: int
    cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))


def coupled_windows(n_drones: int, n_pieces: int, rel: RelativeConstraints,
                    violated: np.ndarray, pad: int) -> list[Window]:
    """The groups of :func:`coupled_groups`, split in time.

    A violated constraint needs its two drones re-planned near its piece only: ``pad``
    pieces either side.  Cells (drone, piece) so marked are joined along each drone's flight
    (consecutive pieces) and by each violated constraint; each component becomes a window
    over its drones and the span of its pieces.  Windows that would re-plan one drone on the
    same piece twice are merged, so that each (drone, piece) belongs to at most one program.
    Windows only touching end to end share the reference's state at the joint, which both
    keep.  Largest first (by drone-pieces), ties by first drone and piece.
    """
    if not violated.any():
        return []
    mark = np.zeros((n_drones, n_pieces), dtype=bool)
    vi, vj, vk = rel.i[violated], rel.j[violated], rel.piece[violated]
    for off in range(-pad, pad + 1):
        k = np.clip(vk + off, 0, n_pieces - 1)
        mark[vi, k] = True
        mark[vj, k] = True
    cell = np.arange(n_drones * n_pieces).reshape(n_drones, n_pieces)
    run = mark[:, :-1] & mark[:, 1:]
    a = np.concatenate([cell[:, :-1][run], cell[vi, vk]])
    b = np.concatenate([cell[:, 1:][run], cell[vj, vk]])
    g = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(cell.size, cell.size))
    _, label = connected_components(g, directed=False)
    marked = np.flatnonzero(mark.ravel())
    spans: dict[int, list[int]] = {}
    for c, lab in zip(marked.tolist(), label[marked].tolist(), strict=True):
        spans.setdefault(lab, []).append(c)
    windows = []
    for cells in spans.values():
        arr = np.asarray(cells)
        drones, pieces = np.unique(arr // n_pieces), arr % n_pieces
        windows.append(Window(drones.tolist(), int(pieces.min()), int(pieces.max()) + 1,
                              np.column_stack([arr // n_pieces, pieces])))
    return sorted(windows, key=lambda w: (-len(w.drones) * (w.stop - w.first), w.drones[0],
                                          w.first))


def waves(units: list[_Unit]) -> list[list[int]]:
    """Rounds of units that can be solved at once: no two in a round re-plan one drone on
    one piece.  First fit, in the units' order (largest first); one round when the units'
    drones are disjoint (the groups)."""
    rounds: list[list[int]] = []
    held: list[dict[int, list[tuple[int, int]]]] = []  # per round: drone -> spans re-planned
    for u, (members, (first, stop)) in enumerate(units):
        r = next((r for r, spans in enumerate(held)
                  if not any(f < stop and first < t for d in members
                             for f, t in spans.get(d, ()))), len(rounds))
        if r == len(rounds):
            rounds.append([])
            held.append({})
        rounds[r].append(u)
        for d in members:
            held[r].setdefault(d, []).append((first, stop))
    return rounds


def split_halfplanes(rel: RelativeConstraints, reference: np.ndarray, side: str,
                     share: np.ndarray | float = 0.5) -> HalfPlanes:
    """One side of every constraint in ``rel``, as fixed half-planes on that side's drone.

    With ``m_c = n . (X_i,c - X_j,c) - d`` the reference margin of control point ``c``,
    ``side="i"`` gives drone ``i`` the half-planes ``n . X_i,c >= n . X_i,c(ref) - share m_c``
    and ``side="j"`` gives drone ``j`` ``-n . X_j,c >= -n . X_j,c(ref) - share m_c``.
    ``share=0.5`` splits the room at the midpoint, so that the two sides together imply the
    relative constraint; ``share=1`` gives one drone all of it, which is the exact relative
    constraint when the other drone keeps its reference trajectory.  Drone indices are those
    of the fleet.
    """
    pi = np.einsum("mcd,md->mc", reference[rel.i, rel.piece], rel.normal)
    pj = np.einsum("mcd,md->mc", reference[rel.j, rel.piece], rel.normal)
    room = np.reshape(share, (-1, 1)) * (pi - pj - rel.offset[:, None])
    if side == "i":
        return HalfPlanes(rel.i.copy(), rel.piece.copy(), rel.normal.copy(), pi - room)
    return HalfPlanes(rel.j.copy(), rel.piece.copy(), -rel.normal, -pj - room)


def coupled_groups(n_drones: int, rel: RelativeConstraints,
                   violated: np.ndarray) -> list[list[int]]:
    """Connected components (of two or more drones) of the graph of violated constraints.

    Largest first, ties by first drone: the order is deterministic.
    """
    if not violated.any():
        return []
    g = sp.coo_matrix((np.ones(int(violated.sum())), (rel.i[violated], rel.j[violated])),
                      shape=(n_drones, n_drones))
    _, label = connected_components(g, directed=False)
    groups: dict[int, list[int]] = {}
    for d, lab in enumerate(label):
        groups.setdefault(int(lab), []).append(d)
    out = [members for members in groups.values() if len(members) > 1]
    return sorted(out, key=lambda m: (-len(m), m[0]))


def group_constraints(rel: RelativeConstraints, members: list[int],
                      n_drones: int) -> RelativeConstraints:
    """The constraints of ``rel`` between two of ``members``, indexed within ``members``."""
    index = np.full(n_drones, -1, dtype=np.int64)
    index[members] = np.arange(len(members))
    inside = rel.select((index[rel.i] >= 0) & (index[rel.j] >= 0))
    return replace(inside, i=index[inside.i], j=index[inside.j])


def _group_program(
    prob: TrajectoryProblem, members: list[int], imposed: RelativeConstraints,
    reference: np.ndarray, busy: np.ndarray, build: Callable[..., TrajectoryQP],
    window: tuple[int, int], owner: np.ndarray | None = None,
    deferred: np.ndarray | None = None, loose: _Loose | None = None,
    hold: int | None = None,
) -> tuple[TrajectoryQP, int, int]:
    """The program of one group: joint RSFC inside, fixed half-planes against the rest.

    Against a drone that keeps its reference trajectory on that piece while this program is
    solved the half-plane is the exact relative constraint; against a drone that another
    program of the same wave re-plans there (``busy``: (N, K)) it is the midpoint split.
    Constraints with one end outside are met by the reference (broken ones join their ends
    in a window, which owns them).
    The group is re-planned on pieces ``window = (first, stop)`` only (see
    :func:`window_problem`), with the constraints of those pieces.  With ``loose``, in a
    program of at least ``loose.drones`` drones, the constraints inside that the reference
    meets by ``loose.room`` [m] or more are midpoint splits too (fact 5 of the module).
    With ``hold`` (pieces), a window (given ``owner``, even one whose breaches span the
    whole flight; not a whole-flight group, which comes after failed windows) re-plans each
    drone only within ``hold`` pieces of the window's constraints that the reference has it
    closer than twice
    their separation (its breaches among them), and holds its other pieces at the reference
    (:func:`~swarmsync.trajopt.hold_pieces`): the window's drones over its whole span were
    most of a window's variables (at 256 drones the largest program has 36,036 variables
    instead of 49,500, and the stage takes 5.3 s instead of 7.1 s).
    A window's program carries the limit cones its reference comes near
    (:data:`_NEAR_LIMIT`) as the ones to impose first, for a solver that imposes the others
    lazily; a whole-flight group's, every cone.
    Returns the built program, its number of half-planes and how many of them are such
    splits.
    """
    first, stop = window
    index = np.full(prob.n_drones, -1, dtype=np.int64)
    index[members] = np.arange(len(members))
    in_i, in_j = index[imposed.i] >= 0, index[imposed.j] >= 0
    # a breach the reference still has, of a window solved in a later wave (``owner``: (N, K)
    # window of each cell, ``deferred``: per window), is met jointly there: not here
    keep = (imposed.piece >= first) & (imposed.piece < stop) & (in_i | in_j)
    if owner is not None and deferred is not None:
        oi, oj = owner[imposed.i, imposed.piece], owner[imposed.j, imposed.piece]
        theirs = keep & (oi == oj) & (oi >= 0) & deferred[np.maximum(oi, 0)]
        keep[theirs] = imposed.select(theirs).margins(reference) >= 0.0
    imposed = imposed.select(keep)
    imposed = replace(imposed, piece=imposed.piece - first)
    in_i, in_j = in_i[keep], in_j[keep]
    reference_w = reference[:, first:stop]
    inside = in_i & in_j
    lax = np.zeros(len(imposed), dtype=bool)
    if loose is not None and len(members) >= loose.drones:
        lax[inside] = imposed.select(inside).margins(reference_w) >= loose.room
    parts = []
    for side, mine, other in (("i", in_i & ~in_j, imposed.j), ("j", in_j & ~in_i, imposed.i)):
        share = np.where(busy[other[mine], imposed.piece[mine] + first], 0.5, 1.0)
        parts.append(split_halfplanes(imposed.select(mine), reference_w, side, share))
    for side in ("i", "j"):
        parts.append(split_halfplanes(imposed.select(lax), reference_w, side, 0.5))
    hp = HalfPlanes(index[np.concatenate([p.drone for p in parts])],
                    np.concatenate([p.piece for p in parts]),
                    np.vstack([p.normal for p in parts]), np.vstack([p.bound for p in parts]))
    qp = build(window_problem(prob, members, first, stop, reference),
               group_constraints(imposed.select(~lax), members, prob.n_drones), halfplanes=hp)
    if hold is not None and owner is not None:  # a window (not a whole-flight group)
        near = imposed.margins(reference_w) < imposed.offset
        free = np.zeros((len(members), stop - first), dtype=bool)
        for end, mine in ((imposed.i, in_i & near), (imposed.j, in_j & near)):
            for off in range(-hold, hold + 1):
                free[index[end[mine]], np.clip(imposed.piece[mine] + off, 0, stop - first - 1)] \
                    = True
        # (None: the reference breaks a held piece's row; nothing close: all re-planned)
        held = hold_pieces(qp, ~free, reference[members, first:stop]) if free.any() else None
        qp = qp if held is None else held
    # a window's limits that its reference comes near: the cones to impose first (when the
    # caller's solver imposes them lazily); a whole-flight group's, every cone
    likely = (np.ones(qp.problem.n_soc3, dtype=bool) if owner is None
              else cones_near_limit(qp, reference[members, first:stop], _NEAR_LIMIT))
    qp = replace(qp, likely_cones=likely)
    return qp, len(hp), 2 * int(lax.sum())


#: A program of :func:`_group_program` imposes first the limit cones its reference comes
#: within this fraction of (speed or acceleration above 70 % of the limit).  At 256 drones
#: that is 2,605 of the largest window's 20,925 cones, and its solution meets all the others
#: with a quarter of their limit to spare, or more: one solve, in 1.5 s instead of 2.5 s.
_NEAR_LIMIT = 0.3


@dataclass(frozen=True)
class _Loose:
    """Which pairs inside a program :func:`_group_program` splits: those the reference meets
    by ``room`` [m] or more, in programs of at least ``drones`` drones."""

    room: float
    drones: int


class _Proofs:
    """The proofs of infeasibility (:func:`_proven_infeasible`) of one decomposed solve; the
    linear one is made once per set of drones and constraints (a failed program's drones are
    checked before its joint retry, :func:`_solve_waves`, and again when the attempt fails),
    and a check with the cones makes only the conic part after it."""

    def __init__(self, prob: TrajectoryProblem, build: Callable[..., TrajectoryQP],
                 proved: Callable[[], None] | None = None,
                 time_left: Callable[[], float] | None = None) -> None:
        self.prob, self.build, self.proved = prob, build, proved
        self.time_left = time_left or (lambda: math.inf)
        self.made: dict[tuple[int, ...], tuple[RelativeConstraints, bool]] = {}

    def __call__(self, members: list[int], imposed: RelativeConstraints,
                 cones: bool = False, iterations: int = 60) -> bool:
        key = tuple(members)
        hit = self.made.get(key)
        if hit is None or hit[0] is not imposed:
            hit = (imposed, _proven_infeasible(self.prob, members, imposed, self.build,
                                               time_limit=self.time_left()))
            self.made[key] = hit
            self._proved()
        if hit[1] or not cones:
            return hit[1]
        out = _proven_infeasible(self.prob, members, imposed, self.build, cones=True,
                                 iterations=iterations, linear=False,
                                 time_limit=self.time_left())
        self._proved()
        return out

    def _proved(self) -> None:
        if self.proved is not None:
            self.proved()


def _proven_infeasible(prob: TrajectoryProblem, members: list[int],
                       imposed: RelativeConstraints, build: Callable[..., TrajectoryQP],
                       cones: bool = False, iterations: int = 60,
                       linear: bool = True, time_limit: float = math.inf) -> bool:
    """Whether the group's own constraints (no half-planes) have no solution at all: a
    proof that the joint program, which contains them, is infeasible too.

    Checked on the linear rows alone (a relaxation, :func:`linear_part_infeasible`), and with
    ``cones``, if those have a solution, with the speed and acceleration cones as well
    (Clarabel's certificate of primal infeasibility, within ``iterations``: bounded by
    iterations, not time, like the group programs, so that the outcome does not depend on
    the machine's load).  The cones matter: at 256 drones (seed 1) a group of 22 whose
    linear rows are feasible has no solution within the limits (the certificate in 40
    iterations, 2.3 s), and without the proof the
    planner went on to the joint program of all 256 drones, which cannot be solved within
    its time limit at that size.  The full check is for a group that failed over whole
    flights (the joint program comes next); a failed window's drones, whose whole-flight
    groups usually solve, get the linear one only.  ``linear=False`` skips the linear
    check (its rows are known to have a solution).  ``time_limit`` [s] is what the caller
    has left (its time budget): a check cut short there proves nothing.
    """
    qp = build(subproblem(prob, members), group_constraints(imposed, members, prob.n_drones))
    left = max(time_limit, 1e-3)
    if linear and linear_part_infeasible(qp.problem, min(PROOF_TIME_LIMIT, left)):
        return True
    if not cones:
        return False
    sol = solve_trajectory_qp(qp, SolverOptions(max_iter=iterations, time_limit=left))
    return sol.raw_status == "PrimalInfeasible"


def solve_decomposed(
    prob: TrajectoryProblem, initial: np.ndarray, near: RelativeConstraints,
    far: RelativeConstraints, solve: Solver, build: Callable[..., TrajectoryQP],
    margin: float, lazy_rounds: int, lookahead: float = 3.0, pad: int | None = 4,
    loose: float = math.inf, loose_drones: int = 48, proof_iterations: int = 60,
    proved: Callable[[], None] | None = None, conic_proof: bool = True, hold: bool = False,
    time_left: Callable[[], float] | None = None, whole_flights: bool = True,
) -> tuple[np.ndarray | None, RelativeConstraints, Decomposition]:
    """Control points of the whole fleet from per-group programs, or ``None`` if one fails.

    ``initial`` (N, K, n + 1, 2) are the per-drone flights without relative constraints (the
    reference); ``near`` the constraints imposed from the start; ``far`` the deferred ones
    (met by the reference with room to spare), of which those that a re-planned drone comes
    within ``margin`` [m] of are added back (with all those within ``lookahead`` [m]), for
    up to ``lazy_rounds`` rounds (then ``None``: the joint program imposes them all).

    With ``pad`` the groups are first re-planned in time windows only (:func:`coupled_windows`:
    ``pad`` pieces around their violated constraints, the reference elsewhere), which are
    far smaller programs.  A window can be too tight where a drone it does not re-plan
    passes close by: a window that fails takes in those drones (closer than their
    separation to one of its drones on its pieces) and the solve is repeated, up to
    ``_GROWTHS`` times.  A window can also be too short, its drones pinned to their
    reference a few pieces from their meeting: once it has no more drones to take in (or
    has taken them in ``_GROWTHS`` times), it is made longer by ``2 pad`` pieces each side,
    up to ``_WIDENINGS`` times (:func:`_widened`; at 256 drones, seed 27, a window of 3-6
    drones over pieces 57-67 failed with every neighbour taken in, and solved over 49-75,
    where the whole-flight groups that came next took 38 s).  All that stops when the
    failed window's own constraints are proven infeasible over whole flights (checked at
    each failure: then so is every program that contains them, and the report says so);
    otherwise the groups are then re-planned over the whole flight.
    A whole-flight group that fails grows the same way (merging the groups it meets), up to
    ``_GROWTHS`` times, unless its own linear rows are infeasible or it has more than
    ``_GROW_MOST`` drones: at 256 drones (seed 1) a pair failed against the half-planes of
    its neighbours, and the joint program of the whole fleet is too large to be the next
    step.

    ``loose`` and ``loose_drones`` split the loose pairs of large programs (fact 5 above;
    ``math.inf`` never does).  ``proof_iterations`` bounds the conic check of a failed
    whole-flight group (:func:`_proven_infeasible`); ``proved``, if given, is called after
    each proof is made (the planner's clock counts it as solving), and ``time_left``, if
    given, says how many seconds a proof may still take (the planner's time budget; a proof
    cut short proves nothing, and the planner's next check ends the plan).  ``conic_proof=False``
    leaves that check out (the linear one, made already, decides): for a caller that will
    not try the joint program either way, it only words the report (at 128 drones, seed 8,
    it took 13-15 s a failed attempt for groups of 43 and 47 drones).  With ``hold``, each
    window re-plans its drones only near their close approaches (``pad`` pieces around
    them) and holds their other pieces (:func:`_group_program`); a window that fails so is
    solved again with every piece free before it counts as failed.  ``whole_flights=False``
    returns the failed window instead of going on to whole-flight groups (the planner's
    choice for a fleet beyond its joint program, except on its last attempt); windows
    that ran out of lazy rounds without a failure still go on to them.

    Returns the control points, the constraints imposed in the end and a report; when a
    group fails, the report says which, and whether its own constraints are provably
    infeasible (then so is the joint program).
    """
    lax = _Loose(loose, loose_drones) if math.isfinite(loose) else None
    proofs = _Proofs(prob, build, proved, time_left)
    margins = near.margins(initial)
    violated = margins < 0.0
    groups = coupled_groups(prob.n_drones, near, violated)
    tally = [0, (0, 0)]  # programs solved and the largest, over every attempt
    if pad is not None and groups:
        units, owner = _window_units(prob, near, margins, pad)
        lead = None  # the unit grown after it failed: solved first (see _solve_waves)
        grew = widened = 0
        while True:
            cps, imposed, report, failed = _attempt(prob, initial, near, far, solve, build,
                                                    margin, lazy_rounds, lookahead, units,
                                                    tally, owner, lax, pad, proofs, lead,
                                                    pad if hold else None)
            if cps is not None:
                return cps, imposed, replace(report, groups=groups, windows=len(units))
            if failed is None:
                break
            if proofs(report.failed or [], imposed):
                # the window's drones cannot be separated even over whole flights: neither
                # can a grown window, their group, nor the joint program (at 256 drones a
                # group of 201 would take its time limit to say so; at 128 drones, seed 0,
                # the first window of 12 is proven so in 0.35 s, where growing it to 23
                # and 31 drones took 4.6 s before the same proof on 31 drones, 2.8 s)
                return None, imposed, replace(report, groups=groups, windows=len(units),
                                              proven_infeasible=True)
            # its close neighbours taken in, up to _GROWTHS times; then more pieces
            grown = _grown(units[failed], near, margins) if grew < _GROWTHS else None
            if grown is not None:
                grew += 1
            elif widened < _WIDENINGS:
                grown = _widened(units[failed], pad, prob.grid.n_pieces)
                widened += 1
            if grown is None:
                break
            units[failed], lead = grown, failed
        if not whole_flights and failed is not None:  # (not lazy rounds run out)
            return None, imposed, replace(report, groups=groups, windows=len(units))
    whole = (0, prob.grid.n_pieces)
    units = [(members, whole) for members in groups]
    lead = None
    for _ in range(_GROWTHS + 1):
        cps, imposed, report, failed = _attempt(prob, initial, near, far, solve, build,
                                                margin, lazy_rounds, lookahead, units, tally,
                                                None, lax, pad, proofs, lead,
                                                pad if hold else None)
        if cps is not None or failed is None:
            break
        if len(units[failed][0]) > _GROW_MOST:
            break
        grown = _grown(units[failed], near, margins)
        if grown is None or proofs(units[failed][0], imposed):
            break
        units, lead = _absorb(units, failed, grown[0]), 0
    report = replace(report, groups=groups)
    if report.failed is not None:
        report = replace(report, proven_infeasible=proofs(
            report.failed, imposed, cones=conic_proof, iterations=proof_iterations))
    return cps, imposed, report


#: How many times a failed window may take in its close neighbours before whole flights.
_GROWTHS = 3

#: The most drones of a failed whole-flight group that grows (a larger one goes straight to
#: the fallback: at 256 drones, seed 1, a failed group of 94 grew to 113, whose program
#: took minutes to fail again).
_GROW_MOST = 24


#: How many times a failed window is made longer (:func:`_widened`) once no more drones
#: can be taken in (or ``_GROWTHS`` have been), before whole flights.
_WIDENINGS = 2


def _widened(unit: _Unit, pad: int, n_pieces: int) -> _Unit | None:
    """``unit`` over ``2 pad`` more pieces each side (within the flight), or ``None`` when
    it spans the whole flight already."""
    members, (first, stop) = unit
    span = (max(0, first - 2 * pad), min(n_pieces, stop + 2 * pad))
    return None if span == (first, stop) else (members, span)


def _absorb(units: list[_Unit], failed: int, members: list[int]) -> list[_Unit]:
    """Whole-flight ``units`` with unit ``failed`` grown to ``members``, and every other
    unit that shares a drone with it merged into it (whole-flight groups do not overlap)."""
    mine = set(members)
    rest = [u for at, u in enumerate(units) if at != failed]
    merged = True
    while merged:
        merged = False
        for u in list(rest):
            if mine & set(u[0]):
                mine |= set(u[0])
                rest.remove(u)
                merged = True
    return [(sorted(mine), units[failed][1]), *rest]


def _grown(unit: _Unit, near: RelativeConstraints, margins: np.ndarray) -> _Unit | None:
    """``unit`` with the drones that come closer to its drones than their separation on its
    pieces (``margins`` of ``near`` below the offset, at the reference), or ``None`` when
    there are none to add."""
    members, (first, stop) = unit
    in_i, in_j = np.isin(near.i, members), np.isin(near.j, members)
    close = ((in_i != in_j) & (near.piece >= first) & (near.piece < stop)
             & (margins < near.offset))
    extra = set(np.where(in_i, near.j, near.i)[close].tolist()) - set(members)
    if not extra:
        return None
    return sorted(set(members) | extra), (first, stop)


def _attempt(
    prob: TrajectoryProblem, initial: np.ndarray, near: RelativeConstraints,
    far: RelativeConstraints, solve: Solver, build: Callable[..., TrajectoryQP],
    margin: float, lazy_rounds: int, lookahead: float, units: list[_Unit],
    tally: list, owner: np.ndarray | None, loose: _Loose | None = None,
    patch_pad: int | None = None, proofs: _Proofs | None = None, lead: int | None = None,
    hold: int | None = None,
) -> tuple[np.ndarray | None, RelativeConstraints, Decomposition, int | None]:
    """One decomposed solve of :func:`solve_decomposed`: one program per unit, in waves.

    The units of a wave (:func:`waves`) are solved at once, each against the trajectories
    the waves before left (its reference: edge states, half-planes).  Every constraint the
    reference meets is kept met (jointly inside a unit, by half-planes against the rest), and
    each breach is met jointly by its own window (``owner``: (N, K) unit of each breach's
    cells, -1 elsewhere; ``None``: every unit owns the breaches between its drones), so
    safety does not depend on the order.
    A lazy round brings back the far constraints the solution comes close to.  With
    ``patch_pad``, the breaches among them are mended first by a wave of their own windows
    (``patch_pad`` pieces around each, see :func:`_patch`) on top of the solution, which
    keeps everything else it meets; if one of those fails, or without ``patch_pad``, the
    round re-solves the units that the far constraints came close to (and those that
    earlier patches mended), and every unit of the later waves (their references change).
    ``lead``: a unit likely to fail (grown after it failed), solved ahead of its wave's
    others (:func:`_solve_waves`).
    At 256 drones the one lazy round re-solved a window of 76 drones over the whole flight
    (4.6 s), for 32 breaches between a few drones each.  The last item is the unit that
    failed.
    """
    rounds, wave = _waves_of(units)
    results: dict[int, np.ndarray] = {}
    imposed = near
    lazy_added = 0
    split = [0]
    pending = set(range(len(units)))
    mended: set[tuple[int, int]] = set()  # (drone, piece) ends of the breaches patches met
    cps = initial.copy()

    def report(failed: list[int] | None = None) -> Decomposition:
        return Decomposition([], split[0], lazy_added, tally[0], tally[1], failed=failed)

    for _ in range(lazy_rounds + 1):
        if pending:
            start = int(min(wave[u] for u in pending))
            cps = initial.copy()
            for u in sorted(results, key=lambda v: wave[v]):  # what the re-solve starts from
                if wave[u] < start or (wave[u] == start and u not in pending):
                    _place(cps, units[u], results[u])
            todo = [[u for u in rounds[r] if r > start or u in pending]
                    for r in range(start, len(rounds))]
            failed = _solve_waves(prob, units, todo, start, wave, cps, imposed, owner, solve,
                                  build, tally, split, loose, results, proofs, lead, hold)
            if failed is not None:
                return None, imposed, report(units[failed][0]), failed
        left = far.margins(cps) if len(far) else np.zeros(0)
        if not (left < margin).any():
            return cps, imposed, report(), None
        # only re-planned pieces can come close to a far constraint: re-plan their units,
        # with every far constraint within `lookahead` of breaking (saves rounds)
        close = left < max(margin, lookahead)
        added = far.select(close)
        lazy_added += len(added)
        imposed = concat_constraints(imposed, added)
        far = far.select(~close)
        pieces = added.piece.tolist()
        ends = set(zip(added.i.tolist(), pieces, strict=True)) | set(
            zip(added.j.tolist(), pieces, strict=True))
        patched = None if patch_pad is None else _patch(prob, cps, imposed, solve, build,
                                                        patch_pad, tally, split, loose, proofs,
                                                        hold)
        if patched is not None:
            cps, pending = patched, set()
            mended |= ends
            continue
        ends |= mended
        mended = set()
        pending = {u for u, (members, (first, stop)) in enumerate(units)
                   if any(d in members and first <= k < stop for d, k in ends)}
    return None, imposed, report(), None


def _window_units(prob: TrajectoryProblem, rel: RelativeConstraints, margins: np.ndarray,
                  pad: int) -> tuple[list[_Unit], np.ndarray]:
    """The windows of the breaches of ``rel`` (``margins`` below zero; :func:`coupled_windows`)
    as units, each with the drones that come closer than their separation on its pieces
    (:func:`_grown`), and the (N, K) window that owns each breach's cell (-1 elsewhere)."""
    windows = coupled_windows(prob.n_drones, prob.grid.n_pieces, rel, margins < 0.0, pad)
    owner = np.full((prob.n_drones, prob.grid.n_pieces), -1, dtype=np.int64)
    for u, w in enumerate(windows):
        owner[w.cells[:, 0], w.cells[:, 1]] = u
    units: list[_Unit] = [(w.drones, (w.first, w.stop)) for w in windows]
    return [_grown(unit, rel, margins) or unit for unit in units], owner


def _waves_of(units: list[_Unit]) -> tuple[list[list[int]], np.ndarray]:
    """:func:`waves` of ``units``, and the wave of each unit."""
    rounds = waves(units)
    wave = np.zeros(len(units), dtype=int)
    for r, us in enumerate(rounds):
        wave[us] = r
    return rounds, wave


def _place(cps: np.ndarray, unit: _Unit, result: np.ndarray) -> None:
    """Write a unit's solution into the fleet's control points."""
    members, (first, stop) = unit
    cps[members, first:stop] = result


def _solve_waves(
    prob: TrajectoryProblem, units: list[_Unit], todo: list[list[int]], start: int,
    wave: np.ndarray, cps: np.ndarray, imposed: RelativeConstraints,
    owner: np.ndarray | None, solve: Solver, build: Callable[..., TrajectoryQP],
    tally: list, split: list[int], loose: _Loose | None, results: dict[int, np.ndarray],
    proofs: _Proofs | None = None, lead: int | None = None, hold: int | None = None,
) -> int | None:
    """Solve the units ``todo[r]`` of waves ``start + r`` in turn, each against ``cps`` as
    the waves before left it (updated in place, and ``results`` per unit); the unit that
    failed, or ``None``.

    In the wave of unit ``lead`` (when no program of it splits loose pairs), the units up to
    ``lead`` in the wave's order are solved first: when one fails, it is the first failure
    of the wave, the unit this returns either way, and the others are not solved.  A unit
    grown after it failed usually fails again (64 drones seed 20: whole-flight groups of 3,
    6, 13 and 17 drones in turn, each attempt solving the 10-14 groups of the fleet).

    A program that fails with its loose pairs split is solved again with all of them joint,
    unless ``proofs`` shows the drones of one such program infeasible over whole flights
    (their own constraints): then nothing containing them can be solved, and that unit is
    the one that failed (at 256 drones, seed 4, a window of 62 drones over the whole flight
    is proven infeasible in 16 s by the linear rows; its joint retry took 75 s to say so as
    well, on each of two attempts)."""
    for r, now in enumerate(todo, start=start):
        busy = np.zeros(cps.shape[:2], dtype=bool)  # re-planned while these are solved
        for u in now:
            members, (first, stop) = units[u]
            busy[members, first:stop] = True
        deferred = wave > r  # solved (again) in a later wave
        built = [_group_program(prob, units[u][0], imposed, cps, busy, build, units[u][1],
                                owner, deferred, loose, hold) for u in now]
        ahead = now.index(lead) + 1 if lead in now and not any(b[2] for b in built) else 0
        sols = solve([qp for qp, _, _ in built[:ahead]]) if ahead else []
        first_failure = next((at for at, sol in enumerate(sols)
                              if sol is None and not _relaxable(built[at])), None)
        if first_failure is not None:  # (nothing to retry, no proof to make)
            _count(built[:ahead], tally, split)
            return now[first_failure]
        if ahead < len(built):
            sols += solve([qp for qp, _, _ in built[ahead:]])
        # a program that held pieces or split loose pairs, and that failed: again with every
        # piece free and every pair joint
        again = [at for at, sol in enumerate(sols) if sol is None and _relaxable(built[at])]
        # one of them proven infeasible dooms the attempt: no retry, that unit failed
        doomed = next((at for at in again
                       if proofs is not None and proofs(units[now[at]][0], imposed)), None)
        if doomed is not None:
            again = []
        if again:
            tally[0] += len(again)
            rebuilt = [_group_program(prob, units[now[at]][0], imposed, cps, busy, build,
                                      units[now[at]][1], owner, deferred) for at in again]
            for at, sol, b in zip(again, solve([qp for qp, _, _ in rebuilt]), rebuilt,
                                  strict=True):
                sols[at], built[at] = sol, b
        _count(built, tally, split)
        if doomed is not None:
            return now[doomed]
        for u, sol in zip(now, sols, strict=True):
            if sol is None:
                return u
            results[u] = sol
            _place(cps, units[u], sol)
    return None


def _relaxable(built: tuple[TrajectoryQP, int, int]) -> bool:
    """Whether a program (as :func:`_group_program` returns it) held pieces or split loose
    pairs: built without either, it has more room."""
    return built[0].free is not None or built[2] > 0


def _count(built: list[tuple[TrajectoryQP, int, int]], tally: list, split: list[int]) -> None:
    """Add programs ``built`` (as :func:`_group_program` returns them) to the counts of
    programs, the largest program and the split half-planes."""
    for qp, n_split, _ in built:
        tally[0] += 1
        tally[1] = max(tally[1], (qp.problem.n_variables, qp.problem.n_constraints))
        split[0] += n_split


def _patch(prob: TrajectoryProblem, cps: np.ndarray, imposed: RelativeConstraints,
           solve: Solver, build: Callable[..., TrajectoryQP], pad: int, tally: list,
           split: list[int], loose: _Loose | None,
           proofs: _Proofs | None = None, hold: int | None = None) -> np.ndarray | None:
    """``cps`` with the breaches of ``imposed`` mended, or ``None`` if a program fails.

    The breaches get windows of their own (:func:`coupled_windows`, ``pad`` pieces, with the
    drones that come closer than their separation on their pieces), solved in waves on top
    of ``cps`` like the first windows on top of the reference: each keeps every constraint
    ``cps`` meets, so the result meets all of ``imposed``.
    """
    units, owner = _window_units(prob, imposed, imposed.margins(cps), pad)
    if not units:
        return cps
    rounds, wave = _waves_of(units)
    out = cps.copy()
    failed = _solve_waves(prob, units, rounds, 0, wave, out, imposed, owner, solve, build,
                          tally, split, loose, {}, proofs, hold=hold)
    return None if failed is not None else out


def concat_constraints(a: RelativeConstraints, b: RelativeConstraints) -> RelativeConstraints:
    """The constraints of ``a`` followed by those of ``b``."""
    rm = None
    if a.reference_margin is not None and b.reference_margin is not None:
        rm = np.concatenate([a.reference_margin, b.reference_margin])
    return RelativeConstraints(np.concatenate([a.i, b.i]), np.concatenate([a.j, b.j]),
                               np.concatenate([a.piece, b.piece]),
                               np.vstack([a.normal, b.normal]),
                               np.concatenate([a.offset, b.offset]), rm)
