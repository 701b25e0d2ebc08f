"""The solver adapters: one place that knows Clarabel's API, and HiGHS's for the assignment.

Problems are stated in Clarabel's form: minimise ``1/2 x'Px + q'x`` subject to
``A x + s = b``, ``s`` in a product of cones listed in row order (zero cone for equalities,
non-negative orthant for ``A x <= b`` rows, second-order cones of dimension 3 for norm bounds).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Generator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from swarmsync._checks import check, flag, positive, real, whole

__all__ = ["MAX_CONE_ROUNDS", "MAX_ITERATIONS", "MIN_ITERATIONS", "PROOF_TIME_LIMIT",
           "ClarabelSolve", "ConeProblem", "ConeSolution", "LinearRelaxation",
           "LinearSolution", "MilpSolution", "SolverOptions", "Solves", "cone_problem_solves",
           "cone_room", "linear_part_infeasible", "rows_of", "run_solves",
           "solve_cone_problem", "solve_linear_part", "solve_lp", "solve_milp",
           "worker_threads"]


def worker_threads(threads: int | None) -> int:
    """Threads for independent solves: ``threads``, or by default one per CPU, at most 8
    (Clarabel and HiGHS release the GIL while they solve)."""
    return max(1, threads if threads is not None else min(os.cpu_count() or 1, 8))


#: Fewest and most interior-point iterations a program may take (:attr:`SolverOptions.max_iter`):
#: feasible programs take 20-40, and with 8 the paper's per-drone programs end "out of
#: iterations", which the planner reports as numerical trouble (with 10 it plans).
MIN_ITERATIONS, MAX_ITERATIONS = 10, 10_000

#: Most lazy rounds of the second-order cones (:attr:`SolverOptions.cone_rounds`): each is a
#: solve, and a round that adds no cone ends them anyway.
MAX_CONE_ROUNDS = 100


@dataclass(frozen=True)
class SolverOptions:
    """Clarabel settings used by swarmsync (the defaults favour accuracy, then speed).

    The tolerances are in ``[1e-12, 1e-3]`` (looser ones let the solution break the corridors
    and limits by more than the verifier allows); ``max_iter`` is from
    :data:`MIN_ITERATIONS` to :data:`MAX_ITERATIONS`; ``time_limit`` [s] is > 0, or
    ``math.inf`` for none; ``cone_rounds`` is from 0 to :data:`MAX_CONE_ROUNDS`.
    """

    tol_gap_abs: float = 1e-7
    tol_gap_rel: float = 1e-7
    tol_feas: float = 1e-8
    max_iter: int = 200
    # Clarabel's Ruiz equilibration hurts here: the jerk Hessian is large and nearly singular
    # next to unit-scale corridor rows, and equilibrating them together stalls the solver
    # (InsufficientProgress on long flights); the program is already scaled by construction.
    equilibrate: bool = False
    # Iterative refinement of each KKT solve.  Without it an iteration of the planner's
    # per-drone and window programs costs about half as much, for the same iterations and
    # optimum (to the tolerances), but long grids of short pieces may then run out of
    # iterations: the planner turns it off and retries a failed solve with it.
    refine: bool = True
    time_limit: float = 30.0
    verbose: bool = False
    # Solves with a subset of the second-order cones before one with all (see
    # solve_cone_problem); 0 imposes all from the start.
    cone_rounds: int = 0

    def __post_init__(self) -> None:
        tolerance = real(1e-12, 1e-3)
        check(self, tol_gap_abs=tolerance, tol_gap_rel=tolerance, tol_feas=tolerance,
              max_iter=whole(MIN_ITERATIONS, MAX_ITERATIONS), equilibrate=flag(), refine=flag(),
              time_limit=positive(infinite=True), verbose=flag(),
              cone_rounds=whole(0, MAX_CONE_ROUNDS))


@dataclass(frozen=True)
class ConeProblem:
    """A conic problem in Clarabel's standard form.

    Attributes
    ----------
    P:
        (n, n) upper-triangular CSC cost matrix.
    q:
        (n,) linear cost.
    A, b:
        (m, n) CSC constraint matrix and (m,) right-hand side.
    n_zero, n_nonneg, n_soc3:
        Row counts: ``n_zero`` equality rows, then ``n_nonneg`` inequality rows, then
        ``n_soc3`` second-order cones of dimension 3.
    cost_unit:
        Scale of the cost relative to the one the tolerances were set for: the absolute
        gap tolerance is multiplied by it.
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    n_zero: int
    n_nonneg: int
    n_soc3: int
    cost_unit: float = 1.0

    @property
    def n_variables(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_constraints(self) -> int:
        return int(self.A.shape[0])


@dataclass(frozen=True)
class ConeSolution:
    """A solver result: ``x`` is ``None`` unless ``status`` is ``"solved"``.

    ``last_iterate`` is the solver's last point whatever the status (for diagnosis only).
    """

    status: str
    x: np.ndarray | None
    objective: float
    iterations: int
    seconds: float
    raw_status: str
    last_iterate: np.ndarray | None = None


def solve_cone_problem(prob: ConeProblem, options: SolverOptions | None = None,
                       likely_cones: np.ndarray | None = None) -> ConeSolution:
    """Solve ``prob`` with Clarabel; ``status`` is ``solved``, ``infeasible`` or ``failed``.

    The second-order cones are generated lazily (``options.cone_rounds``): the problem is
    solved first without them, then again with those its solution breaks, and those within
    :data:`_CONE_ROOM` of their bound, added.  A solution that meets every cone left out
    (exactly, not to a tolerance) solves ``prob``: it is optimal for a relaxation and
    feasible for ``prob``.  A relaxation proved infeasible proves ``prob`` infeasible; one
    the solver fails on is reported as failed (``prob``, with more rows, is no easier).
    After ``cone_rounds`` solves that still break cones, ``prob`` is solved with every
    cone.  Iterations and seconds are summed over the solves, and ``max_iter`` and
    ``time_limit`` hold for each.
    ``likely_cones`` (boolean, one per cone) are imposed from the first solve: cones the
    caller expects to bind, which saves a round.
    """
    return run_solves(cone_problem_solves(prob, options, likely_cones))


class ClarabelSolve:
    """One Clarabel solve, set up (the solver built from the program: this holds the GIL)
    and waiting for :meth:`solve` (which releases it, so it may run on another thread)."""

    def __init__(self, prob: ConeProblem, opt: SolverOptions) -> None:
        import clarabel

        settings = clarabel.DefaultSettings()
        settings.verbose = opt.verbose
        settings.tol_gap_abs = opt.tol_gap_abs * prob.cost_unit
        settings.tol_gap_rel = opt.tol_gap_rel
        settings.tol_feas = opt.tol_feas
        settings.max_iter = opt.max_iter
        settings.time_limit = opt.time_limit
        settings.equilibrate_enable = opt.equilibrate
        settings.iterative_refinement_enable = opt.refine
        cones = []
        if prob.n_zero:
            cones.append(clarabel.ZeroConeT(prob.n_zero))
        if prob.n_nonneg:
            cones.append(clarabel.NonnegativeConeT(prob.n_nonneg))
        cones.extend(clarabel.SecondOrderConeT(3) for _ in range(prob.n_soc3))
        t0 = time.perf_counter()
        self._solver = clarabel.DefaultSolver(prob.P, prob.q, prob.A, prob.b, cones, settings)
        self.seconds = time.perf_counter() - t0  # set-up, then set-up and solve
        self._result: Any = None

    def solve(self) -> None:
        """Run the solver (once)."""
        t0 = time.perf_counter()
        self._result = self._solver.solve()
        self.seconds += time.perf_counter() - t0

    def solution(self) -> ConeSolution:
        """The result of :meth:`solve`, read."""
        sol = self._result
        if sol is None:
            raise RuntimeError("ClarabelSolve.solution() before solve()")
        raw = str(sol.status)
        if raw in ("Solved", "AlmostSolved"):
            status = "solved"
        elif "Infeasible" in raw:
            status = "infeasible"
        else:
            status = "failed"
        x = np.asarray(sol.x, dtype=float) if status == "solved" else None
        return ConeSolution(
            status=status,
            x=x,
            objective=float(sol.obj_val),
            iterations=int(sol.iterations),
            seconds=self.seconds,
            raw_status=raw,
            last_iterate=np.asarray(sol.x, dtype=float) if len(sol.x) else None,
        )


#: A computation that needs Clarabel solves along the way: it yields each one set up, to be
#: run (:meth:`ClarabelSolve.solve`, on any thread) before it is resumed, and returns its
#: result.
Solves = Generator[ClarabelSolve, None, Any]


def run_solves(steps: Solves) -> Any:
    """The result of ``steps``, its solves run on this thread as they come."""
    try:
        while True:
            next(steps).solve()
    except StopIteration as done:
        return done.value


def cone_problem_solves(prob: ConeProblem, options: SolverOptions | None = None,
                        likely_cones: np.ndarray | None = None,
                        ) -> Generator[ClarabelSolve, None, ConeSolution]:
    """:func:`solve_cone_problem` as :data:`Solves`: a caller with many programs sets up
    the next one while Clarabel solves the last on another thread (the set-up and the
    Python around a solve hold the GIL, the solve does not)."""
    opt = options or SolverOptions()
    every = likely_cones is not None and bool(likely_cones.all())  # (nothing to leave out)
    if opt.cone_rounds <= 0 or prob.n_soc3 == 0 or every:
        return (yield from _clarabel_solves(prob, opt))
    n_lin = prob.n_zero + prob.n_nonneg
    keep = np.zeros(prob.n_soc3, dtype=bool) if likely_cones is None else likely_cones.copy()
    spent, seconds = 0, 0.0
    for _ in range(opt.cone_rounds):
        rows = np.concatenate([np.ones(n_lin, dtype=bool), np.repeat(keep, 3)])
        sub = replace(prob, A=rows_of(prob.A, rows), b=prob.b[rows], n_soc3=int(keep.sum()))
        sol = yield from _clarabel_solves(sub, opt)
        spent, seconds = spent + sol.iterations, seconds + sol.seconds
        if sol.x is None:  # infeasible (a proof for prob), or failed: as prob would
            return replace(sol, iterations=spent, seconds=seconds)
        s = (prob.b[n_lin:] - (prob.A @ sol.x)[n_lin:]).reshape(-1, 3)
        room = cone_room(s)
        if not (room[~keep] < 0.0).any():
            return replace(sol, iterations=spent, seconds=seconds)
        keep |= room < _CONE_ROOM * np.maximum(s[:, 0], 1e-12)
    sol = yield from _clarabel_solves(prob, opt)
    return replace(sol, iterations=spent + sol.iterations, seconds=seconds + sol.seconds)


def _clarabel_solves(prob: ConeProblem, opt: SolverOptions,
                     ) -> Generator[ClarabelSolve, None, ConeSolution]:
    """One Clarabel solve of ``prob`` as it is (every cone it lists), as :data:`Solves`."""
    step = ClarabelSolve(prob, opt)
    yield step
    return step.solution()


def cone_room(s: np.ndarray) -> np.ndarray:
    """How far inside its second-order cone each (C, 3) slack ``s = b - A x`` of 3-cones
    lies: ``s_0 - |(s_1, s_2)|`` (negative: the cone is broken)."""
    return s[:, 0] - np.hypot(s[:, 1], s[:, 2])


#: Cones a lazy round adds besides those broken: those within this fraction of their bound
#: (fewer rounds: the cones next to a broken one usually bind too).
_CONE_ROOM = 0.05


def rows_of(a: sp.csc_matrix, rows: np.ndarray) -> sp.csc_matrix:
    """The rows of CSC matrix ``a`` where boolean ``rows`` is true, renumbered in order
    (a mask on the stored entries: no conversion to rows and back)."""
    take = rows[a.indices]
    new_row = np.cumsum(rows) - 1
    kept = np.concatenate([[0], np.cumsum(take)])
    return sp.csc_matrix((a.data[take], new_row[a.indices[take]], kept[a.indptr]),
                         shape=(int(rows.sum()), a.shape[1]))


@dataclass(frozen=True)
class LinearSolution:
    """Result of :func:`solve_linear_part`: ``status`` is ``solved``, ``infeasible`` or
    ``failed``; ``x`` is ``None`` unless solved."""

    status: str
    x: np.ndarray | None
    seconds: float


#: Seconds a check of a program's linear rows may take by default (one that stops there
#: proves nothing).
PROOF_TIME_LIMIT = 30.0


def solve_linear_part(prob: ConeProblem, time_limit: float = PROOF_TIME_LIMIT,
                      ) -> LinearSolution:
    """Minimise ``q'x`` over the equality and inequality rows of ``prob`` alone (HiGHS).

    The cost matrix and the second-order cones are dropped: the linear program is a
    relaxation of ``prob``, so ``infeasible`` here is a proof (from the simplex method, in a
    fraction of the time an interior-point method needs to give up) that ``prob`` is
    infeasible.  With the elastic slacks of a trajectory program, the minimiser names the
    constraints that cannot be met.
    """
    from scipy.optimize import linprog

    a = prob.A.tocsr()
    nz, nn = prob.n_zero, prob.n_nonneg
    t0 = time.perf_counter()
    res = linprog(
        prob.q, A_ub=a[nz : nz + nn] if nn else None, b_ub=prob.b[nz : nz + nn] if nn else None,
        A_eq=a[:nz] if nz else None, b_eq=prob.b[:nz] if nz else None, bounds=(None, None),
        method="highs", options={"time_limit": time_limit, "presolve": True},
    )
    seconds = time.perf_counter() - t0
    if res.status == 0:
        return LinearSolution("solved", np.asarray(res.x, dtype=float), seconds)
    return LinearSolution("infeasible" if res.status == 2 else "failed", None, seconds)


@dataclass(frozen=True)
class MilpSolution:
    """Result of :func:`solve_milp`: ``status`` is ``optimal``, ``infeasible``, ``failed`` or
    (when a deadline was given and HiGHS reached it) ``time_limit``; ``x`` is ``None`` unless
    optimal."""

    status: str
    x: np.ndarray | None
    objective: float
    message: str


def solve_lp(cost: np.ndarray, a: sp.csc_matrix, row_lower: np.ndarray,
             row_upper: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> MilpSolution:
    """Minimise ``cost'x`` subject to ``row_lower <= a x <= row_upper`` and ``lower <= x <=
    upper`` (infinite bounds are ``inf``): HiGHS's dual simplex method with its presolve,
    through ``highspy``; the status is ``optimal``, ``infeasible`` or ``failed``.

    The same settings as ``scipy.optimize.milp`` with continuous variables, without its
    wrapper's Python loop over the columns (0.3 s of the 256-drone assignment's 4 s).  On
    the assignment's relaxations (the paper; 64 drones seeds 0-19; ``dense``, ``ring`` and
    ``swap`` 48 drones seeds 0-7; 16 drones seeds 0-4; 128 drones seeds 0-3; 256 drones
    seed 0) HiGHS 1.16 here returns the vertex of scipy 1.17's HiGHS 1.12 bit for bit (the
    vertex decides plans, see :mod:`swarmsync.assignment`).
    """
    return LinearRelaxation(cost, a, row_lower, row_upper, lower, upper).solve()


class LinearRelaxation:
    """A linear program on HiGHS, as :func:`solve_lp` solves it, that can take more rows and
    be solved again from its last basis: cutting planes for a few dual simplex iterations
    each, not a solve from scratch.  At 256 drones (seed 1) the assignment's relaxation took
    20,592 iterations (3.6 s); with one more row, 111 (0.14 s).

    Parameters
    ----------
    cost, a, row_lower, row_upper, lower, upper:
        ``min cost'x`` subject to ``row_lower <= a x <= row_upper`` and
        ``lower <= x <= upper`` (infinite bounds are ``inf``).
    devex:
        Price the dual simplex method's rows by Devex weights instead of HiGHS's default
        (dual steepest edge, where it judges that worth its cost).  On the assignment's
        large relaxations it needs far fewer iterations, if dearer ones: at 256 drones
        7,463 instead of 20,963 (2.2 s instead of 3.3 s), at 512 drones 14,445 instead of
        74,289 (15.9 s instead of 34.4 s), to the same objective; at 64 drones as many.
        Where the optimum is not one vertex, another may come back.
    """

    def __init__(self, cost: np.ndarray, a: sp.csc_matrix, row_lower: np.ndarray,
                 row_upper: np.ndarray, lower: np.ndarray, upper: np.ndarray, *,
                 devex: bool = False) -> None:
        self._h = _highs(cost, a, row_lower, row_upper, lower, upper)
        self._h.setOptionValue("presolve", "on")
        if devex:
            self._h.setOptionValue("simplex_dual_edge_weight_strategy", _HIGHS_DEVEX)

    def solve(self, deadline: float = math.inf) -> MilpSolution:
        """Solve the program as it now stands (from the last basis, after the first time),
        stopping at ``deadline`` (a :func:`time.perf_counter` time) if it comes first."""
        return _run(self._h, deadline)

    def add_rows(self, rows: sp.csr_matrix, lower: np.ndarray, upper: np.ndarray) -> None:
        """Add the constraints ``lower <= rows x <= upper`` (one per row of ``rows``)."""
        rows = sp.csr_matrix(rows)
        self._h.addRows(rows.shape[0], np.asarray(lower, dtype=float),
                        np.asarray(upper, dtype=float), rows.nnz,
                        rows.indptr[:-1].astype(np.int32), rows.indices.astype(np.int32),
                        rows.data.astype(float))


#: HiGHS's ``simplex_dual_edge_weight_strategy`` of Devex pricing.
_HIGHS_DEVEX = 1

#: HiGHS's presolve rule number of probing (``kPresolveRuleProbing``), switched off through
#: the bit mask ``presolve_rule_off``.
_HIGHS_PROBING = 15


def solve_milp(cost: np.ndarray, a: sp.csc_matrix, row_lower: np.ndarray,
               row_upper: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               gap: float, deadline: float = math.inf, *, start: np.ndarray | None = None,
               thorough: bool = False) -> MilpSolution:
    """Minimise ``cost'x`` over integer ``x`` subject to ``row_lower <= a x <= row_upper`` and
    ``lower <= x <= upper`` (infinite bounds are ``inf``) by HiGHS's branch and bound, through
    ``highspy``; it stops within ``gap`` (absolute) of the optimum.

    Two settings differ from HiGHS's defaults unless ``thorough``, chosen on the
    assignment's small programs (0-1 variables, rows of ones): no probing in the presolve,
    and no feasibility-jump heuristic.  At 64 drones the program over the drones whose
    relaxed choices are fractional then takes 0.06-0.09 s instead of 0.17-0.25 s (through
    ``scipy.optimize.milp``, which cannot switch either off), probing being 0.13 s of it
    (HiGHS itself suggests switching it off when it runs long), to the same optimal
    objective.  On a hard program they are what HiGHS needs: without them, 28 drones at six
    goals whose arrival rings overlap (8,772 rows) found no feasible assignment in 15
    minutes, its cut rounds at the root never ending; with them, the optimum in 41 s.
    ``start``, a feasible solution, gives the search a bound to prune by from the outset.
    """
    h = _highs(cost, a, row_lower, row_upper, lower, upper, integer=True)
    if not thorough:
        h.setOptionValue("presolve_rule_off", 1 << _HIGHS_PROBING)
        h.setOptionValue("mip_heuristic_run_feasibility_jump", False)
    if start is not None:
        import highspy

        known = highspy.HighsSolution()
        known.col_value = np.asarray(start, dtype=float)
        known.value_valid = True
        h.setSolution(known)
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("mip_abs_gap", float(gap))
    return _run(h, deadline)


def linear_part_infeasible(prob: ConeProblem, time_limit: float = PROOF_TIME_LIMIT) -> bool:
    """Whether the equality and inequality rows of ``prob`` alone have no solution: then
    neither has ``prob`` (they are a relaxation of it), a proof in a fraction of the time an
    interior-point method on ``prob`` needs to give up.

    Only the verdict is needed, not a vertex.  Programs of ``_IPX_ROWS`` rows or more go to
    HiGHS's interior-point method (IPX) without crossover: on group programs of 128 drones
    (41,280 variables, 173,000 rows) it takes 2.4-2.9 s instead of the dual simplex
    method's 5.0-5.8 s.  Smaller ones stay with the simplex method
    (:func:`solve_linear_part`), as fast or faster there (35,000 rows: 0.26 s instead of
    0.32 s).  On the 15 proofs of 128 drones seed 8, 256 drones seeds 4 and 5 and dense 48
    drones seed 6 (5 infeasible) IPX gave the simplex method's verdicts, in 51 s instead of
    120 s in all.  ``False`` also when HiGHS stops for any other reason (a time limit: no
    proof).
    """
    if prob.A.shape[0] < _IPX_ROWS:
        return solve_linear_part(prob, time_limit).status == "infeasible"
    import highspy

    nz, nn = prob.n_zero, prob.n_nonneg
    b = prob.b[: nz + nn]
    h = _highs(prob.q, rows_of(prob.A, np.arange(prob.A.shape[0]) < nz + nn),
               np.concatenate([b[:nz], np.full(nn, -np.inf)]), b,
               np.full(prob.A.shape[1], -np.inf), np.full(prob.A.shape[1], np.inf))
    h.setOptionValue("solver", "ipx")
    h.setOptionValue("run_crossover", "off")
    h.setOptionValue("time_limit", float(time_limit))
    h.run()
    return bool(h.getModelStatus() == highspy.HighsModelStatus.kInfeasible)


#: Rows from which :func:`linear_part_infeasible` uses the interior-point method (at about
#: 50,000-60,000 rows the two methods take the same time).
_IPX_ROWS = 100_000


def _run(h: Any, deadline: float = math.inf) -> MilpSolution:
    """Run the ``highspy`` solver ``h`` (see :func:`_highs`) and read its result; with a
    finite ``deadline`` (a :func:`time.perf_counter` time) HiGHS stops there, and the status
    is then ``time_limit``."""
    import highspy

    if math.isfinite(deadline):
        # (HiGHS's time limit counts the solver's run time so far: a relaxation solved
        # again after more rows has spent some already)
        left = max(deadline - time.perf_counter(), 1e-3)
        h.setOptionValue("time_limit", float(left + h.getRunTime()))
    h.run()
    model = h.getModelStatus()
    message = h.modelStatusToString(model)
    if model == highspy.HighsModelStatus.kTimeLimit:
        return MilpSolution("time_limit", None, float("nan"), message)
    if model == highspy.HighsModelStatus.kOptimal:
        x = np.asarray(h.getSolution().col_value, dtype=float)
        return MilpSolution("optimal", x, float(h.getInfo().objective_function_value), message)
    infeasible = model == highspy.HighsModelStatus.kInfeasible
    return MilpSolution("infeasible" if infeasible else "failed", None, float("nan"), message)


def _highs(cost: np.ndarray, a: sp.csc_matrix, row_lower: np.ndarray, row_upper: np.ndarray,
           lower: np.ndarray, upper: np.ndarray, integer: bool = False) -> Any:
    """A silent ``highspy`` solver holding the program ``min cost'x``,
    ``row_lower <= a x <= row_upper``, ``lower <= x <= upper`` (integer ``x`` if
    ``integer``; infinite bounds are ``inf``)."""
    import highspy

    # The binding itself, not its Python subclass ``Highs``: that one enables callbacks on
    # construction, which prints HiGHS's banner to standard output before the output flag
    # can be cleared (and a plan's output is the caller's).
    h = highspy._Highs()  # type: ignore[attr-defined]  # (in highspy.__all__, not its stubs)
    h.setOptionValue("output_flag", False)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = int(a.shape[1]), int(a.shape[0])
    lp.col_cost_ = np.asarray(cost, dtype=float)
    lp.col_lower_ = np.asarray(lower, dtype=float)
    lp.col_upper_ = np.asarray(upper, dtype=float)
    lp.row_lower_ = np.asarray(row_lower, dtype=float)
    lp.row_upper_ = np.asarray(row_upper, dtype=float)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a.indptr
    lp.a_matrix_.index_ = a.indices
    lp.a_matrix_.value_ = a.data.astype(float)
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger] * lp.num_col_
    h.passModel(lp)
    return h
