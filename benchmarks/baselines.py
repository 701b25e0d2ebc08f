"""Baselines the planner is measured against, on the very problems the planner builds.

Three references, each answering one question about a stage of ``swarmsync``:

- :func:`solve_with_cvxpy`: the joint trajectory program written in cvxpy as a user would
  (one variable per drone, a quadratic-form jerk cost, the equality, corridor and limit
  constraints as cvxpy expressions) and solved by the same solver, Clarabel, through cvxpy.
  How much does the hand-assembled program save over a modelling layer?
- :func:`kkt_bound`: one sparse LU factorisation and solve of the KKT system of the program's
  equality-constrained part.  An interior-point method factors a larger system of this kind
  once per iteration, so this is a lower bound on any solver's time for the program.
- :func:`compare_search`: ``networkx.astar_path`` against :func:`swarmsync.search.astar` on
  the same roadmap, costs and queries.

Every function here only reads a :class:`~swarmsync.solvers.ConeProblem` or a
:class:`~swarmsync.roadmap.Roadmap`; nothing is copied from the planner's internals.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from swarmsync.roadmap import Roadmap
from swarmsync.search import astar, edge_costs
from swarmsync.solvers import ConeProblem, SolverOptions

__all__ = [
    "CvxpyResult",
    "KktResult",
    "SearchComparison",
    "compare_search",
    "cone_problem_from_npz",
    "cone_problem_to_npz",
    "kkt_bound",
    "roadmap_adjacency",
    "search_queries",
    "solve_with_cvxpy",
    "symmetric_hessian",
]


# -- the cone problem on disk (the cvxpy baseline runs in a time-limited subprocess) ------------


def cone_problem_to_npz(prob: ConeProblem, path: str, blocks: int) -> None:
    """Write ``prob`` to ``path`` (numpy ``.npz``) with the number of per-drone variable blocks.

    ``blocks`` is the number of drones: the first ``n - extra`` variables split evenly into
    that many blocks (one per drone), as :func:`solve_with_cvxpy` declares them.
    """
    P, A = prob.P.tocsc(), prob.A.tocsc()
    np.savez(
        path,
        P_data=P.data, P_indices=P.indices, P_indptr=P.indptr, P_shape=np.array(P.shape),
        A_data=A.data, A_indices=A.indices, A_indptr=A.indptr, A_shape=np.array(A.shape),
        q=prob.q, b=prob.b,
        cones=np.array([prob.n_zero, prob.n_nonneg, prob.n_soc3]),
        blocks=np.array([blocks]), cost_unit=np.array([prob.cost_unit]),
    )


def cone_problem_from_npz(path: str) -> tuple[ConeProblem, int]:
    """Read a problem written by :func:`cone_problem_to_npz`; returns it and its block count."""
    with np.load(path) as f:
        P = sp.csc_matrix((f["P_data"], f["P_indices"], f["P_indptr"]),
                          shape=tuple(f["P_shape"]))
        A = sp.csc_matrix((f["A_data"], f["A_indices"], f["A_indptr"]),
                          shape=tuple(f["A_shape"]))
        n_zero, n_nonneg, n_soc3 = (int(v) for v in f["cones"])
        prob = ConeProblem(P=P, q=np.array(f["q"]), A=A, b=np.array(f["b"]), n_zero=n_zero,
                           n_nonneg=n_nonneg, n_soc3=n_soc3,
                           cost_unit=float(f["cost_unit"][0]) if "cost_unit" in f else 1.0)
        return prob, int(f["blocks"][0])


def symmetric_hessian(prob: ConeProblem) -> sp.csc_matrix:
    """The full symmetric (n, n) cost matrix from the upper triangle Clarabel takes."""
    upper = sp.triu(prob.P, format="csc")
    return (upper + sp.triu(upper, k=1, format="csc").T).tocsc()


# -- (a) cvxpy ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class CvxpyResult:
    """Wall times [s] of the cvxpy formulation and what it found.

    Attributes
    ----------
    build_seconds:
        Declaring variables, cost and constraints (``cp.Problem(...)``).
    solve_seconds:
        ``Problem.solve``: cvxpy's canonicalisation plus Clarabel.
    solver_seconds:
        Clarabel's own time as cvxpy reports it (``solver_stats.solve_time``).
    total_seconds:
        ``build_seconds + solve_seconds``: what a user waits for.
    status, objective:
        cvxpy's status and optimal value (in Clarabel's ``1/2 x'Px + q'x`` units).
    """

    build_seconds: float
    solve_seconds: float
    solver_seconds: float | None
    total_seconds: float
    status: str
    objective: float | None

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return asdict(self)


def solve_with_cvxpy(prob: ConeProblem, blocks: int,
                     options: SolverOptions | None = None) -> CvxpyResult:
    """Write ``prob`` in cvxpy and solve it with Clarabel through cvxpy.

    The program is the one Clarabel receives from the planner: minimise
    ``1/2 x'Px + q'x`` s.t. ``A_eq x = b_eq``, ``A_in x <= b_in`` and, for every limit cone
    with rows ``(t, u1, u2)`` of ``s = b - A x``, ``||(s_u1, s_u2)|| <= s_t``.  A user would
    declare one variable per drone (its control points, ``(K (n + 1) 2,)`` in the scaled
    frame), so that is what is declared; the constraints are sparse-matrix expressions per
    constraint family and one vectorised ``cp.SOC`` for all cones (the favourable way to
    write them: a constraint object per row or per cone is slower still).

    Parameters
    ----------
    prob:
        The planner's joint program (``PlanResult.qp.problem``).
    blocks:
        Number of drones; the first ``blocks * per_drone`` variables are the drones' control
        points, any remainder (elastic slacks) is one more variable.
    options:
        Clarabel settings, passed through cvxpy so both runs solve to the same tolerances.
    """
    import cvxpy as cp

    opt = options or SolverOptions()
    t0 = time.perf_counter()
    n = prob.n_variables
    per = n // max(blocks, 1)
    drones = [cp.Variable(per, name=f"drone{i}") for i in range(blocks)]
    rest = n - per * blocks
    parts: list[Any] = list(drones)
    if rest:
        parts.append(cp.Variable(rest, name="extra"))
    x = cp.hstack(parts) if len(parts) > 1 else parts[0]
    cost = 0.5 * cp.quad_form(x, symmetric_hessian(prob), assume_PSD=True)
    if np.any(prob.q):
        cost = cost + prob.q @ x
    A = prob.A.tocsr()
    e0, e1 = 0, prob.n_zero
    i1 = e1 + prob.n_nonneg
    cons: list[Any] = []
    if prob.n_zero:
        cons.append(A[e0:e1] @ x == prob.b[e0:e1])
    if prob.n_nonneg:
        cons.append(A[e1:i1] @ x <= prob.b[e1:i1])
    if prob.n_soc3:
        rows = i1 + 3 * np.arange(prob.n_soc3)
        s_t = prob.b[rows] - A[rows] @ x
        s_u = cp.vstack([prob.b[rows + 1] - A[rows + 1] @ x, prob.b[rows + 2] - A[rows + 2] @ x])
        cons.append(cp.SOC(s_t, s_u, axis=0))  # column k of s_u is the k-th cone's vector part
    problem = cp.Problem(cp.Minimize(cost), cons)
    t1 = time.perf_counter()
    problem.solve(
        solver=cp.CLARABEL,
        tol_gap_abs=opt.tol_gap_abs * prob.cost_unit,
        tol_gap_rel=opt.tol_gap_rel,
        tol_feas=opt.tol_feas,
        max_iter=opt.max_iter,
        equilibrate_enable=opt.equilibrate,
    )
    t2 = time.perf_counter()
    stats = problem.solver_stats
    solver_s = None if stats is None or stats.solve_time is None else float(stats.solve_time)
    value = problem.value
    objective = float(value) if value is not None and np.isfinite(value) else None
    return CvxpyResult(build_seconds=t1 - t0, solve_seconds=t2 - t1, solver_seconds=solver_s,
                       total_seconds=t2 - t0, status=str(problem.status), objective=objective)


# -- (b) the KKT lower bound ---------------------------------------------------------------------


@dataclass(frozen=True)
class KktResult:
    """Times [s] of one factorisation and solve of the equality-constrained KKT system.

    Attributes
    ----------
    factor_seconds, solve_seconds:
        Median over the repeats of ``splu`` and of the triangular solves.
    seconds:
        Median of their sum: the bound.
    size, nnz:
        Order and non-zeros of the KKT matrix.
    residual:
        Relative residual ``||K z - rhs|| / ||rhs||`` of the solution (a check of the bound's
        honesty: a bound from a wrong solve is no bound).
    """

    factor_seconds: float
    solve_seconds: float
    seconds: float
    size: int
    nnz: int
    residual: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return asdict(self)


def kkt_bound(prob: ConeProblem, reg: float = 1e-9, repeat: int = 5) -> KktResult:
    """Factor and solve ``[[P + reg I, A_eq'], [A_eq, -reg I]] z = [-q, b_eq]``.

    This is the Newton step of the program without its inequalities and cones; an
    interior-point solver factors a system at least this large (the same plus the
    inequality and cone rows) at every iteration, so one such solve bounds any solver from
    below.  ``reg`` mirrors the static regularisation such solvers add; the Hessian is
    singular on its own (quadratics have no jerk).
    """
    n = prob.n_variables
    m = prob.n_zero
    a_eq = prob.A.tocsr()[:m]
    top = sp.hstack([symmetric_hessian(prob) + reg * sp.identity(n), a_eq.T])
    bottom = sp.hstack([a_eq, -reg * sp.identity(m)])
    kkt = sp.vstack([top, bottom], format="csc")
    rhs = np.concatenate([-prob.q, prob.b[:m]])
    factor_t, solve_t, total_t = [], [], []
    z = np.zeros(n + m)
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        lu = splu(kkt)
        t1 = time.perf_counter()
        z = lu.solve(rhs)
        t2 = time.perf_counter()
        factor_t.append(t1 - t0)
        solve_t.append(t2 - t1)
        total_t.append(t2 - t0)
    res = float(np.linalg.norm(kkt @ z - rhs) / max(float(np.linalg.norm(rhs)), 1e-300))
    return KktResult(factor_seconds=float(np.median(factor_t)),
                     solve_seconds=float(np.median(solve_t)), seconds=float(np.median(total_t)),
                     size=n + m, nnz=int(kkt.nnz), residual=res)


# -- (c) search --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SearchComparison:
    """``swarmsync.search.astar`` against ``networkx.astar_path`` on the same queries.

    Attributes
    ----------
    queries:
        Number of (source, target) queries.
    rounds:
        Times the whole query set was run (the figures are medians over the rounds).
    nodes, edges:
        Size of the roadmap graph.
    ours_seconds, networkx_seconds:
        Median over the repeats of the total time [s] of all queries.
    ratio:
        ``networkx_seconds / ours_seconds`` (above 1: ours is faster).
    max_cost_difference:
        Largest relative difference of the path costs the two found (both are exact, so it
        should be round-off).
    """

    queries: int
    rounds: int
    nodes: int
    edges: int
    ours_seconds: float
    networkx_seconds: float
    ratio: float
    max_cost_difference: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return asdict(self)


def roadmap_adjacency(rm: Roadmap) -> sp.csr_matrix:
    """(V, V) symmetric CSR matrix of the search cost of every roadmap edge."""
    cost = edge_costs(rm)
    e = rm.edges
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    return sp.csr_matrix((np.concatenate([cost, cost]), (rows, cols)),
                         shape=(rm.n_nodes, rm.n_nodes))


def search_queries(rm: Roadmap, limit: int = 200, seed: int = 0) -> list[tuple[int, int]]:
    """Start-to-goal node queries: all of them, or ``limit`` drawn without replacement."""
    pairs = [(int(s), int(g)) for s in rm.start_nodes for g in rm.goal_nodes]
    if len(pairs) <= limit:
        return pairs
    pick = np.random.default_rng(seed).choice(len(pairs), size=limit, replace=False)
    return [pairs[k] for k in np.sort(pick)]


def compare_search(rm: Roadmap, queries: list[tuple[int, int]], repeat: int = 3,
                   min_seconds: float = 0.3, max_repeat: int = 50) -> SearchComparison:
    """Time both A* implementations on ``queries`` over the roadmap ``rm``.

    Both get the same graph (every roadmap edge, weighted by
    :func:`swarmsync.search.edge_costs`) and the same admissible Euclidean heuristic; the
    networkx graph and our CSR matrix are built outside the timed region.  The query set is
    run ``repeat`` times, or more (up to ``max_repeat``) until ours has run ``min_seconds``
    in all, so that a handful of millisecond queries still gives a stable median.
    """
    import networkx as nx

    adj = roadmap_adjacency(rm)
    cost = edge_costs(rm)
    nodes = rm.nodes
    graph = nx.Graph()
    graph.add_nodes_from(range(rm.n_nodes))
    graph.add_weighted_edges_from(
        zip(rm.edges[:, 0].tolist(), rm.edges[:, 1].tolist(), cost.tolist(), strict=True)
    )
    xy = nodes.tolist()

    def heuristic(u: int, v: int) -> float:
        (ux, uy), (vx, vy) = xy[u], xy[v]
        return float(np.hypot(ux - vx, uy - vy))

    ours_t, nx_t = [], []
    ours_cost: list[float] = []
    nx_cost: list[float] = []
    rounds = max(1, repeat)
    k = 0
    while k < rounds:
        k += 1
        t0 = time.perf_counter()
        ours = [astar(nodes, adj, s, t) for s, t in queries]
        t1 = time.perf_counter()
        theirs = []
        for s, t in queries:
            try:
                theirs.append(nx.astar_path(graph, s, t, heuristic=heuristic, weight="weight"))
            except nx.NetworkXNoPath:
                theirs.append([])
        t2 = time.perf_counter()
        ours_t.append(t1 - t0)
        nx_t.append(t2 - t1)
        if k == 1 and t1 > t0:
            rounds = min(max_repeat, max(rounds, math.ceil(min_seconds / (t1 - t0))))
        ours_cost = [c for _, c in ours]
        nx_cost = [nx.path_weight(graph, p, "weight") if p else float("inf") for p in theirs]
    a, b = np.array(ours_cost), np.array(nx_cost)
    both = np.isfinite(a) & np.isfinite(b)
    diff = np.abs(a[both] - b[both]) / np.maximum(np.abs(b[both]), 1e-12)
    mismatch = bool(np.any(np.isfinite(a) != np.isfinite(b)))
    max_diff = float("inf") if mismatch else float(diff.max()) if len(diff) else 0.0
    ours_s, nx_s = float(np.median(ours_t)), float(np.median(nx_t))
    return SearchComparison(queries=len(queries), rounds=len(ours_t), nodes=rm.n_nodes,
                            edges=len(rm.edges),
                            ours_seconds=ours_s, networkx_seconds=nx_s,
                            ratio=nx_s / ours_s if ours_s > 0 else float("inf"),
                            max_cost_difference=max_diff)
