"""Stages 6 and 8: the trajectory program over all drones' Bezier control points
[paper: Eq. 14-19].

Variables are every control point of every drone, in a scaled frame ``X = (p - centre) / L``
so that coordinates are of order one whatever the world size.  The cost is the exact integral
of squared jerk, plus ``acceleration_weight`` times that of squared acceleration (the
paper's minimum jerk when it is 0; block diagonal: one Bernstein Gram block per piece).
Equalities pin the start and arrival states (position, zero velocity, zero acceleration) and
make pieces meet with continuous position, velocity and acceleration.  Inequalities keep every
piece's control points in its Safe Flight Corridor, keep the relative control points of
constrained pairs on the safe side of their RSFC half-plane, and bound velocity and
acceleration through their derivative control points with second-order cones
(``|v_c| <= v_max``: exact per control point, hence sufficient for the whole curve by the
convex-hull property, and tighter than the paper's per-axis boxes).  The initial
trajectories (stage 6) are the same program without RSFC.

:func:`build_trajectory_qp` returns an inspectable :class:`TrajectoryQP`;
:func:`solve_trajectory_qp` solves it.  Assembly is vectorised: every constraint family is one
block of COO triplets.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache

import numpy as np
import scipy.sparse as sp

from swarmsync.bezier import acceleration_cost_matrix, jerk_cost_matrix, split_matrices
from swarmsync.relative_corridors import RelativeConstraints
from swarmsync.safe_corridors import Corridors
from swarmsync.solvers import (
    ClarabelSolve,
    ConeProblem,
    ConeSolution,
    SolverOptions,
    cone_problem_solves,
    cone_room,
    rows_of,
    solve_cone_problem,
)
from swarmsync.timing import TimeGrid

__all__ = [
    "HalfPlanes",
    "TrajectoryProblem",
    "TrajectoryQP",
    "build_trajectory_qp",
    "coarse_problem",
    "cones_near_limit",
    "hold_pieces",
    "jerk_cost",
    "jerk_reference",
    "pinned_control_points",
    "refined_control_points",
    "solve_trajectory_qp",
    "trajectory_qp_solves",
]


@dataclass(frozen=True)
class TrajectoryProblem:
    """Everything the trajectory program needs except the relative corridors.

    Attributes
    ----------
    starts, arrivals:
        (N, 2) start and arrival points [m].
    grid:
        The shared time grid.
    corridors:
        Per drone, its corridors; piece k of drone i lies in corridor ``grid.segment[i, k]``.
    degree:
        Bezier degree of every piece (>= 5 for C2 min-jerk).
    max_speed, max_acceleration:
        Bounds [m/s], [m/s^2] imposed on the derivative control points.
    bounds:
        World bounds [m], used for the scaling.
    final_piece:
        Optional (N, n + 1, 2) control points [m] that fix every drone's last piece (the
        common arrival manoeuvre); ``None`` pins only the arrival state.
    jerk_reference:
        The jerk [m^2/s^5] the cost is normalised by; ``None``: that of rest-to-rest straight
        lines for these drones (:func:`jerk_reference`).  Programs solved separately for parts
        of one fleet share the fleet's value, so that each is scaled like the joint program.
    acceleration_weight:
        Weight ``w`` [s^2] of the squared acceleration in the cost, ``int |j|^2 + w |a|^2 dt``
        (0: minimum jerk alone; see ``PlannerOptions.acceleration_weight`` for why the
        planner sets one).
    pace:
        Optional (N, K) mean speed [m/s] the time grid gives each piece (its path segment's
        length over the segment's duration).  The speed cones of pieces paced at
        :data:`LIKELY_PACE` of ``max_speed`` or more are imposed from the first solve; the
        others, like every cone without it, are generated as solutions break them
        (:func:`swarmsync.solvers.solve_cone_problem`).
    first_points, last_points:
        Optional (N, 3, 2) control points [m] that fix the first three control points of the
        first piece (instead of rest at the start) or the last three of the last piece
        (instead of rest at the arrival point): the position, velocity and acceleration at
        the ends of a window of a longer flight (see :mod:`swarmsync.decomposition`).
    """

    starts: np.ndarray
    arrivals: np.ndarray
    grid: TimeGrid
    corridors: list[Corridors]
    degree: int
    max_speed: float
    max_acceleration: float
    bounds: tuple[float, float, float, float]
    final_piece: np.ndarray | None = None
    jerk_reference: float | None = None
    first_points: np.ndarray | None = None
    last_points: np.ndarray | None = None
    pace: np.ndarray | None = None
    acceleration_weight: float = 0.0

    @property
    def n_drones(self) -> int:
        return len(self.starts)


@dataclass(frozen=True)
class HalfPlanes:
    """Fixed half-planes on single drones: ``normal . p_c >= bound_c`` for every control point.

    One drone's side of a relative corridor split at a fixed line (see
    :mod:`swarmsync.decomposition`): it keeps that drone's piece on its side whatever the other
    drone does, so that the two can be planned in separate programs.

    Attributes
    ----------
    drone, piece:
        (H,) drone index (within the program) and piece of each half-plane.
    normal:
        (H, 2) unit normals.
    bound:
        (H, n + 1) least ``normal . p`` [m] of each control point of the piece.
    """

    drone: np.ndarray
    piece: np.ndarray
    normal: np.ndarray
    bound: np.ndarray

    def __len__(self) -> int:
        return len(self.drone)


@dataclass(frozen=True)
class TrajectoryQP:
    """A built trajectory program and the maps back to control points.

    Attributes
    ----------
    problem:
        The conic problem in Clarabel form.
    shape:
        ``(N, K, n + 1, 2)``: drones, pieces, control points, axes.
    centre, scale:
        ``p = centre + scale * X``.
    relative_rows:
        (M,) first row (in ``problem.A``) of each relative constraint's ``n + 1`` rows (-1
        where :func:`hold_pieces` dropped it).
    counts:
        Row counts per constraint family, for reports.
    likely_cones:
        Boolean per cone: the limits expected to bind (see ``TrajectoryProblem.pace``), or
        ``None``.
    free, held:
        For a program with some pieces held (:func:`hold_pieces`): the control-point
        variables left free (indices into the whole vector, in order), and the whole vector
        with the held ones' values; ``None`` when every control point is a variable.
    """

    problem: ConeProblem
    shape: tuple[int, int, int, int]
    centre: np.ndarray
    scale: float
    relative_rows: np.ndarray
    counts: dict[str, int]
    likely_cones: np.ndarray | None = None
    free: np.ndarray | None = None
    held: np.ndarray | None = None

    @property
    def n_control_variables(self) -> int:
        """Variables of the program that are control points (the rest are slacks)."""
        return int(np.prod(self.shape)) if self.free is None else len(self.free)

    def control_points(self, x: np.ndarray) -> np.ndarray:
        """(N, K, n + 1, 2) control points [m] of a solution vector ``x``."""
        x = np.asarray(x)
        if self.free is not None and self.held is not None:
            whole = self.held.copy()
            whole[self.free] = x[: len(self.free)]
            x = whole
        return self.centre + self.scale * x[: int(np.prod(self.shape))].reshape(self.shape)

    def to_x(self, cps: np.ndarray) -> np.ndarray:
        """Solution vector of control points ``cps`` (N, K, n + 1, 2) [m]."""
        whole = ((np.asarray(cps) - self.centre) / self.scale).ravel()
        return whole if self.free is None else whole[self.free]

    @cached_property
    def equalities(self) -> tuple[sp.csc_matrix, np.ndarray]:
        """``(A_eq, b_eq)``: the equality rows (boundary states, C2 continuity) on the
        control-point variables."""
        p = self.problem
        return p.A[: p.n_zero, : self.n_control_variables].tocsc(), p.b[: p.n_zero]

    def equality_residual(self, x: np.ndarray) -> np.ndarray:
        """``b_eq - A_eq x`` of a solution vector ``x`` (slack variables, if any, ignored)."""
        a_eq, b_eq = self.equalities
        return b_eq - a_eq @ np.asarray(x)[: a_eq.shape[1]]


#: Pieces paced at this fraction of the speed limit or more get their speed cones from the
#: first solve (``TrajectoryProblem.pace``).  At 64 drones the binding speed cones are all
#: on pieces paced at 0.5 of it or more, and most at 0.6 or more.
LIKELY_PACE = 0.6

_LINE_COST = 0.1  # program cost of straight rest-to-rest lines (see build_trajectory_qp)
#: Largest entry of a program's jerk Hessian.  Per-drone programs of 64 drones on a 160-piece
#: grid (h = 1.3 s, T = 208 s) reach 8.8e8 at _LINE_COST: 22 of 64 end "almost solved" and 4
#: off their equalities, in 2,467 iterations; with the Hessian a tenth as large, none, in
#: 1,285.  First grids of the benchmark scenarios stay below the cap (paper 1.2e7, 64 drones
#: 2.9e7, dense 24 drones 6.0e7 which it barely touches).
_HESSIAN_CAP = 5e7


class _Rows:
    """Accumulates COO triplets of one constraint family."""

    def __init__(self) -> None:
        self.r: list[np.ndarray] = []
        self.c: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        self.n = 0

    def add(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, rhs: np.ndarray) -> None:
        """Add ``len(rhs)`` rows; ``rows`` are local (0-based within this call)."""
        self.r.append(np.asarray(rows).ravel() + self.n)
        self.c.append(np.asarray(cols).ravel())
        self.v.append(np.asarray(vals, dtype=float).ravel())
        self.b.append(np.asarray(rhs, dtype=float).ravel())
        self.n += len(np.asarray(rhs).ravel())

    def add_entries(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        """Add coefficients to rows already added (``rows`` are absolute in this family)."""
        self.r.append(np.asarray(rows).ravel())
        self.c.append(np.asarray(cols).ravel())
        self.v.append(np.asarray(vals, dtype=float).ravel())

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if not self.r:
            e = np.zeros(0)
            return e.astype(np.int64), e.astype(np.int64), e, e
        return (np.concatenate(self.r), np.concatenate(self.c), np.concatenate(self.v),
                np.concatenate(self.b))


def build_trajectory_qp(
    prob: TrajectoryProblem,
    relative: RelativeConstraints | None = None,
    elastic: bool = False,
    halfplanes: HalfPlanes | None = None,
) -> TrajectoryQP:
    """Assemble the program of stage 6 (``relative=None``) or stage 8.

    ``halfplanes`` adds fixed per-drone half-planes (the split relative corridors of a
    decomposed solve).

    With ``elastic=True`` every relative constraint gets a slack variable ``sigma_m >= 0``
    (appended after the control points, in units of the scaled frame) with a large linear cost:
    the solve then always succeeds when the corridors alone are feasible, and the constraints
    with ``sigma_m > 0`` are the ones that cannot be met (the diagnosis of an infeasible
    program).
    """
    n_dr = prob.n_drones
    k_pc = prob.grid.n_pieces
    deg = prob.degree
    m = deg + 1
    h = _piece_durations(prob.grid)  # (K,): equal on the shared grid
    xmin, ymin, xmax, ymax = prob.bounds
    centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    scale = max(xmax - xmin, ymax - ymin) / 2
    shape = (n_dr, k_pc, m, 2)
    nv = n_dr * k_pc * m * 2
    n_slack = len(relative) if (elastic and relative is not None) else 0
    idx = np.arange(nv).reshape(shape)
    if prob.pace is not None and np.shape(prob.pace) != (n_dr, k_pc):
        raise ValueError(f"pace must be (drones, pieces) = ({n_dr}, {k_pc}), not "
                         f"{np.shape(prob.pace)}: one mean speed per piece of the grid")

    # -- cost: exact squared jerk, one block per piece scaled by its duration ------------------
    hj = jerk_cost_matrix(deg)
    # Scale the cost so that straight rest-to-rest lines (jerk 720 L^2 / T^5 each) cost
    # _LINE_COST: the solver's absolute gap tolerance then means the same thing for any world
    # and duration.  Below 1 the jerk Hessian (nearly singular, and large on fine grids)
    # dominates the unit-scale corridor rows less: measured on the paper's per-drone programs,
    # 0.1 takes 73 interior-point iterations in all instead of 90 (same optimum), and a 1 s
    # grid program that stalls at 200 iterations with 1 solves in 38; much smaller values
    # save few further iterations and make each one dearer (iterative refinement).
    j_ref = prob.jerk_reference if prob.jerk_reference is not None else jerk_reference(prob)
    cost_scale = 2.0 * _LINE_COST * scale**2 / (_powers(h, 5) * j_ref)  # (K,)
    # On fine grids of slow flights the Hessian grows like h^-5 and swamps the unit-scale
    # rows: its largest entry is capped at _HESSIAN_CAP, and the absolute gap tolerance
    # shrinks with the cost (ConeProblem.cost_unit), so the solve stops at the same accuracy
    shrink = min(1.0, _HESSIAN_CAP / (float(cost_scale.max()) * float(np.abs(hj).max())))
    # with an acceleration weight w [s^2], the cost is int |j|^2 + w |a|^2 dt: a piece's
    # acceleration block is scaled by h^-3, its jerk block's h^-5 times w h^2
    acceleration = (None if not prob.acceleration_weight else
                    np.tile(cost_scale * shrink * _powers(h, 2) * prob.acceleration_weight,
                            n_dr))
    P = _cost_hessian(deg, np.tile(cost_scale * shrink, n_dr), acceleration)
    q = np.zeros(nv)
    if n_slack:
        P = sp.block_diag([P, sp.csc_matrix((n_slack, n_slack))], format="csc")
        q = np.concatenate([q, np.full(n_slack, 1e4 * shrink)])

    # -- equalities ---------------------------------------------------------------------------
    eq = _Rows()
    def pinned(points: np.ndarray | None, rest_at: np.ndarray) -> np.ndarray:
        """(N, 3, 2) scaled pinned control points: given, or three at rest at ``rest_at``."""
        pts = np.repeat(rest_at[:, None, :], 3, axis=1) if points is None else points
        return (np.asarray(pts) - centre) / scale

    first = pinned(prob.first_points, prob.starts)
    for c in range(3):
        eq.add(np.arange(2 * n_dr), idx[:, 0, c, :], np.ones(2 * n_dr), first[:, c])
    fixed_end = 3 if prob.final_piece is None else m  # control points pinned in the last piece
    if prob.final_piece is None:
        last_sc = pinned(prob.last_points, prob.arrivals)
        for c in range(3):
            eq.add(np.arange(2 * n_dr), idx[:, -1, deg - c, :], np.ones(2 * n_dr),
                   last_sc[:, 2 - c])
    else:
        f_sc = (np.asarray(prob.final_piece) - centre) / scale  # (N, m, 2)
        eq.add(np.arange(2 * n_dr * m), idx[:, -1], np.ones(2 * n_dr * m), f_sc)
    if k_pc > 1:
        left, right = idx[:, :-1], idx[:, 1:]
        nr = n_dr * (k_pc - 1) * 2
        r = np.arange(nr)
        # position: X[k, n] - X[k+1, 0] = 0
        eq.add(np.stack([r, r]), np.stack([left[:, :, deg].ravel(), right[:, :, 0].ravel()]),
               np.stack([np.ones(nr), -np.ones(nr)]), np.zeros(nr))
        # with rho = h_k / h_k+1 (1 on the shared grid), for the rows in order
        # (drone, piece, axis): velocity X[k,n] - X[k,n-1] - rho (X[k+1,1] - X[k+1,0]) = 0
        rho = np.broadcast_to((h[:-1] / h[1:])[None, :, None], (n_dr, k_pc - 1, 2)).ravel()
        one = np.ones(nr)
        eq.add(
            np.stack([r] * 4),
            np.stack([left[:, :, deg].ravel(), left[:, :, deg - 1].ravel(),
                      right[:, :, 1].ravel(), right[:, :, 0].ravel()]),
            np.stack([one, -one, -rho, rho]),
            np.zeros(nr),
        )
        # acceleration: X[k,n] - 2X[k,n-1] + X[k,n-2]
        #               - rho^2 (X[k+1,2] - 2X[k+1,1] + X[k+1,0]) = 0
        rho2 = rho * rho
        eq.add(
            np.stack([r] * 6),
            np.stack([left[:, :, deg].ravel(), left[:, :, deg - 1].ravel(),
                      left[:, :, deg - 2].ravel(), right[:, :, 2].ravel(),
                      right[:, :, 1].ravel(), right[:, :, 0].ravel()]),
            np.stack([one, -2 * one, one, -rho2, 2 * rho2, -rho2]),
            np.zeros(nr),
        )

    # -- SFC: A_c X <= (b_c - A_c centre) / scale for every control point -------------------------
    ineq = _Rows()
    a_all, b_all = [], []
    for i in range(n_dr):
        cor = prob.corridors[i]
        seg = prob.grid.segment[i]
        a_all.append(cor.A[seg])
        b_all.append(cor.b[seg])
    a_pc = np.stack(a_all)  # (N, K, 8, 2)
    b_pc = (np.stack(b_all) - np.einsum("nkrd,d->nkr", a_pc, centre)) / scale
    # Bound rows that every corner of the rectangle already meets are redundant: drop them.
    corners = np.stack([prob.corridors[i].corners[prob.grid.segment[i]] for i in range(n_dr)])
    corners_sc = (corners - centre) / scale  # (N, K, 4, 2)
    slack = b_pc[..., None] - np.einsum("nkrd,nkcd->nkrc", a_pc, corners_sc)
    needed = np.ones(b_pc.shape, dtype=bool)
    needed[..., 4:] = np.any(slack[..., 4:, :] < 0, axis=-1)
    dn, dk, dr = np.nonzero(needed)
    n_sfc = len(dn)
    # (corridor row, control point) pairs; the control points pinned by the rest conditions at
    # start and arrival are constants (and free by validation), so they get no rows: a
    # constant row on its bound would leave the interior-point method no strict interior.
    live = np.ones((n_sfc, m), dtype=bool)
    live[dk == 0, :3] = False
    live[dk == k_pc - 1, m - fixed_end :] = False
    # a piece's first control point is the one before's last (C0): in the same corridor its
    # rows are that point's rows again
    seg_of = prob.grid.segment
    same = np.zeros(n_sfc, dtype=bool)
    inner = dk > 0
    same[inner] = seg_of[dn[inner], dk[inner]] == seg_of[dn[inner], dk[inner] - 1]
    live[same, 0] = False
    rr, cc = np.nonzero(live)
    n_rows = len(rr)
    rows = np.repeat(np.arange(n_rows), 2)
    cols = idx[dn[rr], dk[rr], cc].reshape(n_rows * 2)
    vals = a_pc[dn[rr], dk[rr], dr[rr]].reshape(n_rows * 2)
    ineq.add(rows, cols, vals, b_pc[dn[rr], dk[rr], dr[rr]])
    counts = {"sfc": n_rows}

    # -- RSFC: -nrm . X_i + nrm . X_j <= -offset / scale for each control point ------------------
    rel_first = np.zeros(0, dtype=np.int64)
    if relative is not None and len(relative):
        mm = len(relative)
        base = ineq.n
        ci = idx[relative.i, relative.piece]  # (M, m, 2)
        cj = idx[relative.j, relative.piece]
        nrm = relative.normal[:, None, :]
        rel_rows = np.arange(mm * m).reshape(mm, m)
        ineq.add(
            np.stack([rel_rows] * 4, axis=-1),
            np.stack([ci[..., 0], ci[..., 1], cj[..., 0], cj[..., 1]], axis=-1),
            np.stack([-nrm[..., 0].repeat(m, 1), -nrm[..., 1].repeat(m, 1),
                      nrm[..., 0].repeat(m, 1), nrm[..., 1].repeat(m, 1)], axis=-1),
            np.repeat(-relative.offset / scale, m),
        )
        rel_first = base + m * np.arange(mm)
        counts["rsfc"] = mm * m
        if n_slack:
            sig = nv + np.arange(mm)
            ineq.add_entries(base + rel_rows, np.repeat(sig[:, None], m, axis=1), -np.ones((mm, m)))
            ineq.add(np.arange(mm), sig, -np.ones(mm), np.zeros(mm))

    # -- fixed half-planes on single drones: -n . X_c <= -(bound_c - n . centre) / scale ----------
    if halfplanes is not None and len(halfplanes):
        nh = len(halfplanes)
        ch = idx[halfplanes.drone, halfplanes.piece]  # (H, m, 2)
        nrm = np.broadcast_to(halfplanes.normal[:, None, :], ch.shape)
        h_rows = np.arange(nh * m).reshape(nh, m)
        rhs = -(np.asarray(halfplanes.bound) - (halfplanes.normal @ centre)[:, None]) / scale
        ineq.add(np.stack([h_rows, h_rows], axis=-1), ch, -nrm, rhs)
        counts["split"] = nh * m

    # -- limits as second-order cones on derivative control points --------------------------------
    soc = _Rows()
    n_soc = 0
    likely = []
    for order, bound, dmat in (
        (1, prob.max_speed, np.array([-1.0, 1.0])),
        (2, prob.max_acceleration, np.array([1.0, -2.0, 1.0])),
    ):
        factor = np.prod(np.arange(deg, deg - order, -1)) / _powers(h, order)  # n(n-1)/h^2 ..
        rhs_t = bound / (factor * scale)
        nd = m - order
        live = np.ones((k_pc, nd), dtype=bool)
        # derivative control points fixed by the pinned ends (rest, or a window's edge states,
        # which the reference meets) need no cone
        live[0, : 3 - order] = False
        live[-1, max(nd - (fixed_end - order), 0) :] = False
        # C1 / C2 continuity makes a piece's first derivative control point its predecessor's
        # last one: one cone holds for both
        live[1:, 0] = False
        kk, cc = np.nonzero(live)
        ii = np.repeat(np.arange(n_dr), len(kk))
        kk, cc = np.tile(kk, n_dr), np.tile(cc, n_dr)
        nc = len(ii)
        # each cone: row 0 = t (no variables), rows 1, 2 = -(D X)_x, -(D X)_y
        taps = len(dmat)
        cone_base = 3 * np.arange(nc)
        rows_l, cols_l, vals_l = [], [], []
        for ax in range(2):
            for tp in range(taps):
                rows_l.append(cone_base + 1 + ax)
                cols_l.append(idx[ii, kk, cc + tp, ax])
                vals_l.append(-dmat[tp] / rhs_t[kk])
        # each cone is scaled by 1 / bound (which keeps it a cone) so that t = 1: rows of unit
        # scale keep the solver's feasibility tolerance meaningful on the limits
        rhs = np.zeros((nc, 3))
        rhs[:, 0] = 1.0
        soc.add(np.concatenate(rows_l), np.concatenate(cols_l), np.concatenate(vals_l), rhs)
        n_soc += nc
        if prob.pace is not None:
            fast = np.asarray(prob.pace)[ii, kk] >= LIKELY_PACE * prob.max_speed
            likely.append(fast if order == 1 else np.zeros(nc, dtype=bool))
        counts["speed" if order == 1 else "acceleration"] = nc

    er, ec, ev, eb = eq.arrays()
    ir, ic, iv, ib = ineq.arrays()
    sr, sc_, sv, sb = soc.arrays()
    rows_all = np.concatenate([er, ir + eq.n, sr + eq.n + ineq.n])
    A = sp.csc_matrix(
        (np.concatenate([ev, iv, sv]), (rows_all, np.concatenate([ec, ic, sc_]))),
        shape=(eq.n + ineq.n + soc.n, nv + n_slack),
    )
    counts["equalities"] = eq.n
    cone = ConeProblem(P=P, q=q, A=A, b=np.concatenate([eb, ib, sb]), n_zero=eq.n,
                       n_nonneg=ineq.n, n_soc3=n_soc, cost_unit=shrink)
    return TrajectoryQP(problem=cone, shape=shape, centre=centre, scale=float(scale),
                        relative_rows=rel_first + eq.n, counts=counts,
                        likely_cones=np.concatenate(likely) if likely else None)


def hold_pieces(qp: TrajectoryQP, held: np.ndarray, cps: np.ndarray,
                tolerance: float = 1e-7) -> TrajectoryQP | None:
    """``qp`` with the control points of the (drone, piece) cells ``held`` ((N, K) boolean)
    kept at ``cps`` ((N, K, n + 1, 2) [m]): a smaller program over the other control points.

    The held variables are substituted into the cost and every row; a row (or a cone) left
    with no variable is a condition on ``cps`` alone and is dropped when ``cps`` meets it
    (to ``tolerance``, in the program's scaled units; a limit cone to
    :data:`_HELD_CONE_SLACK` of its limit).  A free piece next to a held one is
    then pinned to it by the continuity rows, position, velocity and acceleration, as a
    window's edge is to the reference.  Returns ``None`` when ``cps`` breaks such a row
    (the program with those cells held has no solution), and ``qp`` itself when nothing is
    held.  Not for programs with slack variables.
    """
    p = qp.problem
    nv = int(np.prod(qp.shape))
    if p.n_variables != nv:
        raise ValueError("hold_pieces takes programs without slack variables")
    if qp.free is not None:
        raise ValueError("the program already holds pieces")
    var_held = np.repeat(np.asarray(held, dtype=bool).ravel(), qp.shape[2] * qp.shape[3])
    if not var_held.any():
        return qp
    free = np.flatnonzero(~var_held)
    x_held = np.where(var_held, qp.to_x(cps), 0.0)
    a = p.A.tocsc()
    b = p.b - a @ x_held
    # the cost's gradient from the held part: (P + P' - diag P) x_held on the free ones
    grad = p.P @ x_held + p.P.T @ x_held - p.P.diagonal() * x_held
    a_free = a[:, free]
    used = np.bincount(a_free.indices, minlength=a.shape[0]) > 0
    n_lin = p.n_zero + p.n_nonneg
    keep = used.copy()
    const_eq = ~used[: p.n_zero]
    const_in = ~used[p.n_zero : n_lin]
    if (np.abs(b[: p.n_zero][const_eq]) > tolerance).any() or \
            (b[p.n_zero : n_lin][const_in] < -tolerance).any():
        return None
    cone_used = used[n_lin:].reshape(-1, 3).any(axis=1)
    s = b[n_lin:].reshape(-1, 3)[~cone_used]
    if (cone_room(s) < -_HELD_CONE_SLACK * s[:, 0]).any():
        return None
    keep[n_lin:] = np.repeat(cone_used, 3)
    new_row = np.cumsum(keep) - 1
    rel_rows = np.where(keep[qp.relative_rows], new_row[qp.relative_rows], -1) \
        if len(qp.relative_rows) else qp.relative_rows
    reduced = ConeProblem(
        P=p.P.tocsc()[free][:, free].tocsc(), q=(p.q + grad)[free],
        A=rows_of(a_free, keep), b=b[keep], n_zero=int(keep[: p.n_zero].sum()),
        n_nonneg=int(keep[p.n_zero : n_lin].sum()), n_soc3=int(cone_used.sum()),
        cost_unit=p.cost_unit)
    likely = None if qp.likely_cones is None else qp.likely_cones[cone_used]
    return replace(qp, problem=reduced, relative_rows=rel_rows, likely_cones=likely, free=free,
                   held=x_held)


#: How far (a fraction of the limit) a held piece may break a limit cone: as far as the
#: per-drone flights that windows hold do.  Their solves meet the cones to the solver's
#: tolerance, and the projection onto the equalities moves them by a few 1e-7 of the limit
#: (at 256 drones, seed 5, 2.3e-7 over on one of a 76-drone window's 13,249 held cones).
#: The planner's limits are ``limit_factor`` (0.995) of the scenario's, which the verifier
#: checks.
_HELD_CONE_SLACK = 1e-6


def cones_near_limit(qp: TrajectoryQP, cps: np.ndarray, room: float) -> np.ndarray:
    """The limit cones of ``qp`` (speed and acceleration) that control points ``cps``
    ((N, K, n + 1, 2) [m], the whole program's) come within ``room`` of, as a fraction of
    the limit: one boolean per cone of ``qp.problem``, in order.

    A program re-planned near a reference (a window of :mod:`swarmsync.decomposition`)
    binds the limits that the reference nearly reaches, and few others: these are the
    cones to impose from its first solve, the others lazily
    (:attr:`~swarmsync.solvers.SolverOptions.cone_rounds`).
    """
    p = qp.problem
    n_lin = p.n_zero + p.n_nonneg
    x = qp.to_x(cps)
    if len(x) < p.n_variables:  # (slack variables, at zero)
        x = np.concatenate([x, np.zeros(p.n_variables - len(x))])
    slack = (p.b - p.A @ x)[n_lin:].reshape(-1, 3)
    return cone_room(slack) < room * slack[:, 0]


def _cost_hessian(degree: int, factor: np.ndarray,
                  acceleration: np.ndarray | None = None) -> sp.csc_matrix:
    """Upper triangle of the program's cost Hessian: ``factor[b]`` times the squared-jerk
    block of one piece (plus ``acceleration[b]`` times its squared-acceleration block), for
    every (drone, piece) ``b`` down the diagonal (what ``sp.kron(I, block)`` gives for equal
    factors, built from the block's arrays directly: a fifth of a small program's
    assembly)."""
    if acceleration is None:
        block = _jerk_block(degree)
        data = block.data[None, :] * np.asarray(factor, dtype=float)[:, None]
    else:
        block, jerk = _cost_blocks(degree)
        data = (jerk[None, :] * np.asarray(factor, dtype=float)[:, None]
                + block.data[None, :] * np.asarray(acceleration, dtype=float)[:, None])
    size, nnz = block.shape[0], block.nnz
    copies = len(factor)
    step = np.arange(copies)[:, None]
    indptr = np.append((block.indptr[:-1][None, :] + nnz * step).ravel(), nnz * copies)
    indices = (block.indices[None, :] + size * step).ravel()
    return sp.csc_matrix((data.ravel(), indices, indptr), shape=(size * copies, size * copies))


def _powers(h: np.ndarray, k: int) -> np.ndarray:
    """``h ** k`` by Python's float power, piece by piece: the same bits as the program had
    when its pieces shared one duration (numpy's array power can differ in the last one)."""
    return np.array([x**k for x in h.tolist()])


def _piece_durations(grid: TimeGrid) -> np.ndarray:
    """(K,) piece durations [s] of ``grid``: all ``piece_duration`` on a uniform grid (the
    shared grid, exactly, whatever the rounding of its breaks), else the steps of its breaks
    (a drone's own coarser grid, see :func:`coarse_problem`)."""
    steps = np.diff(grid.breaks)
    h = grid.piece_duration
    if (np.abs(steps - h) <= 1e-9 * abs(h)).all():  # (np.allclose's test, a tenth of its time)
        return np.full(len(steps), h)
    return steps


@lru_cache(maxsize=8)
def _jerk_block(degree: int) -> sp.csc_matrix:
    """Upper triangle of one piece's squared-jerk block in the variable order (control
    point, axis): the per-axis block spread with stride 2 (cached; do not modify)."""
    return sp.csc_matrix(np.triu(np.kron(jerk_cost_matrix(degree), np.eye(2))))


@lru_cache(maxsize=8)
def _cost_blocks(degree: int) -> tuple[sp.csc_matrix, np.ndarray]:
    """One piece's squared-acceleration block as :func:`_jerk_block`, on the entries of
    either block (the jerk block has zeros where the acceleration block has none), and the
    jerk block's values on the same entries (cached; do not modify)."""
    jerk = _jerk_block(degree).toarray()
    acceleration = np.triu(np.kron(acceleration_cost_matrix(degree), np.eye(2)))
    block = sp.csc_matrix((jerk != 0.0) | (acceleration != 0.0), dtype=float)
    cols = np.repeat(np.arange(block.shape[1]), np.diff(block.indptr))
    block.data = acceleration[block.indices, cols]
    values = jerk[block.indices, cols]
    values.setflags(write=False)
    return block, values


def coarse_problem(prob: TrajectoryProblem, span: int) -> tuple[TrajectoryProblem, np.ndarray]:
    """``prob`` on a coarser grid of its own: runs of consecutive pieces in the same segment
    for every drone become pieces of up to ``span`` pieces each (as equal as the run
    allows), and the number of the grid's pieces in each.

    Cut back into those pieces (:func:`refined_control_points`), a flight of the coarse
    problem is a flight of ``prob``: its parts' control points are convex combinations of
    the coarse piece's, so they stay in its corridor, and its derivatives' within their
    limits.  The converse does not hold (a polynomial over a longer piece has less freedom),
    so its optimum costs at least as much as ``prob``'s.  Pieces whose control points
    ``prob`` pins beyond rest (a window's edge states, the arrival manoeuvre) are kept as
    they are.
    """
    if span < 1:
        raise ValueError(f"span must be at least 1 piece, not {span}")
    grid = prob.grid
    k_pc = grid.n_pieces
    seg = grid.segment
    # a new coarse piece may start where any drone changes segment, and must at the pieces
    # whose points are pinned as they are on the grid
    cut = np.ones(k_pc + 1, dtype=bool)
    cut[1:-1] = (seg[:, 1:] != seg[:, :-1]).any(axis=0)
    if prob.first_points is not None and k_pc > 1:
        cut[1] = True
    if (prob.final_piece is not None or prob.last_points is not None) and k_pc > 1:
        cut[k_pc - 1] = True
    edges = np.flatnonzero(cut)
    parts = []
    for run in np.diff(edges).tolist():
        n = -(-run // span)  # pieces of the run
        parts.extend([run // n + 1] * (run % n) + [run // n] * (n - run % n))
    parts_a = np.array(parts, dtype=np.int64)
    if len(parts_a) == k_pc:
        return prob, parts_a
    start = np.concatenate([[0], np.cumsum(parts_a)[:-1]])
    breaks = np.append(grid.breaks[start], grid.breaks[-1])
    coarse = TimeGrid(grid.arrival_time, breaks, seg[:, start])
    pace = None if prob.pace is None else np.asarray(prob.pace)[:, start]
    return replace(prob, grid=coarse, pace=pace), parts_a


def refined_control_points(cps: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """(N, sum(parts), n + 1, 2) control points of the grid's pieces, from the (N, K_c, n + 1,
    2) ones of :func:`coarse_problem`'s pieces that span ``parts`` of them: the same curves,
    each coarse piece cut into equal parts."""
    parts = np.asarray(parts)
    if (parts == 1).all():  # nothing merged (the grid's own pieces)
        return np.asarray(cps)
    n = cps.shape[2] - 1
    out = []
    for k, c in enumerate(parts.tolist()):
        piece = cps[:, k]
        out.append(piece[:, None] if c == 1 else
                   np.einsum("jic,ncd->njid", split_matrices(n, c), piece))
    return np.concatenate(out, axis=1)


def pinned_control_points(prob: TrajectoryProblem) -> np.ndarray:
    """(K, n + 1) mask of the control points that :func:`build_trajectory_qp` fixes for
    every drone: the first three (rest at the start, or a window's edge states), and the last
    three or the whole arrival manoeuvre, whose first three fix the last three of the piece
    before it (C2)."""
    m, k_pc = prob.degree + 1, prob.grid.n_pieces
    pinned = np.zeros((k_pc, m), dtype=bool)
    pinned[0, :3] = True
    if prob.final_piece is None:
        pinned[-1, -3:] = True
    else:
        pinned[-1] = True
        if k_pc > 1:
            pinned[-2, -3:] = True
    return pinned


def jerk_reference(prob: TrajectoryProblem) -> float:
    """Squared jerk [m^2/s^5] of straight rest-to-rest lines (``720 L^2 / T^5`` per drone)."""
    line = np.maximum(np.linalg.norm(prob.arrivals - prob.starts, axis=1), 1.0)
    return float(np.sum(720.0 * line**2 / prob.grid.arrival_time**5))


def solve_trajectory_qp(qp: TrajectoryQP, options: SolverOptions | None = None) -> ConeSolution:
    """Solve a built trajectory program (Clarabel)."""
    return solve_cone_problem(qp.problem, options, qp.likely_cones)


def trajectory_qp_solves(qp: TrajectoryQP, options: SolverOptions | None = None,
                         ) -> Generator[ClarabelSolve, None, ConeSolution]:
    """:func:`solve_trajectory_qp` step by step (:data:`~swarmsync.solvers.Solves`): each
    Clarabel solve is handed to the caller, set up, to run on any thread."""
    return (yield from cone_problem_solves(qp.problem, options, qp.likely_cones))


def jerk_cost(control_points: np.ndarray, piece_duration: float) -> float:
    """Integral of squared jerk [m^2/s^5] of (..., K, n + 1, 2) control points on a uniform grid."""
    cps = np.asarray(control_points)
    hj = jerk_cost_matrix(cps.shape[-2] - 1)
    return float(np.einsum("...id,ij,...jd->...", cps, hj, cps).sum() / piece_duration**5)
