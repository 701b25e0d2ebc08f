"""The joint program: known optimum, feasibility at a known point, constraint families."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from factories import as_solves
from swarmsync.bezier import acceleration_cost_matrix, bernstein, elevation_matrix
from swarmsync.safe_corridors import build_corridors
from swarmsync.timing import TimeGrid, allocate_pieces
from swarmsync.trajopt import (
    TrajectoryProblem,
    TrajectoryQP,
    build_trajectory_qp,
    coarse_problem,
    hold_pieces,
    jerk_cost,
    refined_control_points,
    solve_trajectory_qp,
)


def _line_problem(length: float, duration: float, pieces: int) -> TrajectoryProblem:
    a, b = np.array([0.0, 0.0]), np.array([length, 0.0])
    path = [np.vstack([a, b])]
    cor = build_corridors(path, np.array([1.0]), np.zeros((0, 2)), np.zeros(0),
                          (-1000, -1000, 1000, 1000), 0.0)
    grid = TimeGrid(duration, np.linspace(0, duration, pieces + 1),
                    allocate_pieces(np.array([length]), pieces)[None])
    return TrajectoryProblem(starts=a[None], arrivals=b[None], grid=grid, corridors=cor,
                             degree=7, max_speed=50.0, max_acceleration=50.0,
                             bounds=(-1000, -1000, 1000, 1000))


def _line_control_points(length: float, duration: float, pieces: int, degree: int,
                         progress: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The rest-to-rest line ``x = length * progress(t / duration)`` (a polynomial of
    ``degree``), restricted to each piece and raised to degree 7."""
    breaks = np.linspace(0, duration, pieces + 1)
    cps = np.zeros((1, pieces, 8, 2))
    for k in range(pieces):
        tau = np.linspace(0, 1, degree + 1)
        s = (breaks[k] + tau * (breaks[k + 1] - breaks[k])) / duration
        c = np.linalg.solve(bernstein(degree, tau), length * progress(s))  # exactly
        cps[0, k, :, 0] = c if degree == 7 else elevation_matrix(degree, 7) @ c
    return cps


def _quintic_control_points(length: float, duration: float, pieces: int) -> np.ndarray:
    """The rest-to-rest minimum-jerk line."""
    return _line_control_points(length, duration, pieces, 5,
                                lambda s: 10 * s**3 - 15 * s**4 + 6 * s**5)


def _min_snap_control_points(length: float, duration: float, pieces: int) -> np.ndarray:
    """The rest-to-rest least-snap line (degree 7, at rest to acceleration at both ends)."""
    return _line_control_points(length, duration, pieces, 7,
                                lambda s: 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7)


@pytest.mark.parametrize("pieces", [1, 3, 8])
def test_min_jerk_line_cost_equals_closed_form(pieces: int) -> None:
    length, duration = 100.0, 20.0
    prob = _line_problem(length, duration, pieces)
    qp = build_trajectory_qp(prob)
    sol = solve_trajectory_qp(qp)
    assert sol.status == "solved"
    cps = qp.control_points(sol.x)
    assert jerk_cost(cps, duration / pieces) == pytest.approx(720 * length**2 / duration**5,
                                                               rel=1e-5)


def _acceleration_cost(cps: np.ndarray, h: float) -> float:
    """Integral of the squared acceleration of pieces ``cps`` (N, K, n + 1, 2) of ``h`` s."""
    mat = acceleration_cost_matrix(cps.shape[2] - 1)
    return float(np.einsum("nkia,ij,nkja->", cps, mat, cps)) / h**3


def _program_cost(cps: np.ndarray, h: float, w: float) -> float:
    """The trajectory programs' cost of pieces ``cps`` of ``h`` s: squared jerk plus ``w``
    times squared acceleration, integrated."""
    return jerk_cost(cps, h) + w * _acceleration_cost(cps, h)


def test_an_acceleration_weight_trades_jerk_for_acceleration_optimally() -> None:
    """With ``acceleration_weight`` w the program minimises jerk + w acceleration (both
    squared and integrated): its flight costs no more than the quintic (the least jerk)
    in that sum, has more jerk and less acceleration than it, the more so the larger w;
    and its quadratic form is jerk + w acceleration, measured on the flights of random
    solution vectors, on one scale for every w (w = 0: the minimum-jerk program)."""
    length, duration, pieces = 100.0, 20.0, 8
    h = duration / pieces
    base = _line_problem(length, duration, pieces)
    rng = np.random.default_rng(3)
    ratios = []
    for w in (0.0, 0.3, 3.0):
        qp = build_trajectory_qp(replace(base, acceleration_weight=w))
        upper = qp.problem.P.toarray()
        whole = upper + upper.T - np.diag(np.diag(upper))
        for _ in range(3):
            x = rng.normal(size=qp.n_control_variables)
            cps = qp.control_points(x)
            ratios.append(float(x @ whole @ x) / _program_cost(cps, h, w))
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-9)
    quintic = _quintic_control_points(length, duration, pieces)
    j0, a0 = jerk_cost(quintic, h), _acceleration_cost(quintic, h)
    last_a = a0
    for w in (0.3, 3.0):
        qp = build_trajectory_qp(replace(base, acceleration_weight=w))
        sol = solve_trajectory_qp(qp)
        assert sol.status == "solved"
        cps = qp.control_points(sol.x)
        j, a = jerk_cost(cps, h), _acceleration_cost(cps, h)
        assert j + w * a <= (j0 + w * a0) * (1 + 1e-6)
        assert j > j0 * (1 + 1e-4) and a < last_a * (1 - 1e-4)
        last_a = a


def test_min_jerk_line_on_uneven_pieces_is_the_quintic() -> None:
    # One polynomial fits any grid: on pieces of 2, 6, 3 and 9 s the optimum is still the
    # rest-to-rest quintic, with its closed-form cost.  Continuity across pieces of
    # different lengths and the per-piece cost scaling must both be right for that.
    length, duration = 100.0, 20.0
    prob = _line_problem(length, duration, 4)
    breaks = np.array([0.0, 2.0, 8.0, 11.0, 20.0])
    prob = replace(prob, grid=replace(prob.grid, breaks=breaks))
    qp = build_trajectory_qp(prob)
    sol = solve_trajectory_qp(qp)
    assert sol.status == "solved"
    cps = qp.control_points(sol.x)[0]
    h = np.diff(breaks)
    cost = sum(jerk_cost(cps[k : k + 1], h[k]) for k in range(4))  # piece by piece
    assert cost == pytest.approx(720 * length**2 / duration**5, rel=1e-5)
    for k in range(4):
        tau = np.linspace(0.0, 1.0, 5)
        s = (breaks[k] + tau * h[k]) / duration
        assert np.allclose(bernstein(7, tau) @ cps[k, :, 0],
                           length * (10 * s**3 - 15 * s**4 + 6 * s**5), atol=1e-3)


@pytest.mark.parametrize(("family", "goals", "seed"), [("dense", 3, 67), ("open", 6, 0)])
def test_a_coarse_problems_flight_cut_back_is_a_flight_of_the_grid_costing_no_less(
        family: str, goals: int, seed: int) -> None:
    # Every drone's merged pieces' flight, cut back into the grid's pieces, meets every row
    # of the grid's program (continuity exactly, corridors and limits to the solver's
    # tolerance), and cannot beat the grid's own optimum (of jerk and weighted acceleration,
    # the programs' cost).  On these fleets the median drone's is within 0.1 % of it; a few
    # drones' are 2-22 % above (a wait merged into fewer pieces has less room to shape).
    import swarmsync as ss
    from swarmsync.decomposition import subproblem
    from swarmsync.generate import generate_scenario

    res = ss.plan_detailed(generate_scenario(family, drones=16, goals=goals, zones=30,
                                             seed=seed))
    ratios = []
    for drone in range(16):
        fine = subproblem(res.problem, [drone])
        coarse, parts = coarse_problem(fine, 4)
        assert parts.sum() == fine.grid.n_pieces and parts.max() <= 4
        assert len(parts) < fine.grid.n_pieces / 2
        start = np.cumsum(parts) - parts
        seg = fine.grid.segment[0]
        for k0, c in zip(start.tolist(), parts.tolist(), strict=True):
            assert len(set(seg[k0 : k0 + c].tolist())) == 1  # a piece never spans two segments
        if family == "open":  # the arrival manoeuvre's piece is kept as it is
            assert fine.final_piece is not None and parts[-1] == 1
        fine_qp, coarse_qp = build_trajectory_qp(fine), build_trajectory_qp(coarse)
        fine_sol, coarse_sol = solve_trajectory_qp(fine_qp), solve_trajectory_qp(coarse_qp)
        assert fine_sol.status == coarse_sol.status == "solved"
        flight = refined_control_points(coarse_qp.control_points(coarse_sol.x), parts)
        p = fine_qp.problem
        slack = p.b - p.A @ fine_qp.to_x(flight)
        nz, nn = p.n_zero, p.n_nonneg
        assert np.abs(slack[:nz]).max() < 1e-9
        assert slack[nz : nz + nn].min() > -1e-8
        cones = slack[nz + nn :].reshape(-1, 3)
        assert np.all(np.linalg.norm(cones[:, 1:], axis=1) <= cones[:, 0] + 1e-8)
        h, w = fine.grid.piece_duration, fine.acceleration_weight
        best = _program_cost(fine_qp.control_points(fine_sol.x), h, w)
        assert _program_cost(flight, h, w) >= best * (1 - 1e-6)
        ratios.append(_program_cost(flight, h, w) / best)
    assert float(np.median(ratios)) <= 1.001


def test_built_program_is_feasible_at_a_known_point() -> None:
    length, duration, pieces = 120.0, 30.0, 5
    prob = _line_problem(length, duration, pieces)
    qp = build_trajectory_qp(prob)
    x = qp.to_x(_quintic_control_points(length, duration, pieces))
    p = qp.problem
    s = p.b - p.A @ x
    nz, nn = p.n_zero, p.n_nonneg
    assert np.abs(s[:nz]).max() < 1e-9  # equalities: start, arrival, C2 continuity
    assert s[nz : nz + nn].min() > -1e-9  # corridor rows
    cones = s[nz + nn :].reshape(-1, 3)
    assert np.all(np.linalg.norm(cones[:, 1:], axis=1) <= cones[:, 0] + 1e-12)  # limits


def _held_line(flight: Callable[[float, float, int], np.ndarray], pieces_held: list[int],
               ) -> tuple[TrajectoryQP, np.ndarray, np.ndarray, TrajectoryQP]:
    """The program of a 100 m line in 20 s on 8 pieces, a ``flight`` of it, the cells of
    ``pieces_held`` and the program with them held at the flight."""
    qp = build_trajectory_qp(_line_problem(100.0, 20.0, 8))
    cps = flight(100.0, 20.0, 8)
    held = np.zeros((1, 8), dtype=bool)
    held[0, pieces_held] = True
    small = hold_pieces(qp, held, cps)
    assert small is not None
    return qp, cps, held, small


def test_holding_pieces_of_the_optimum_leaves_the_optimum() -> None:
    """The least-jerk line with three of its eight pieces held at the quintic: the smaller
    program's optimum is still the quintic, held pieces exactly, at its closed-form cost."""
    length, duration, pieces = 100.0, 20.0, 8
    qp, quintic, held, small = _held_line(_quintic_control_points, [0, 3, 7])
    assert small.problem.n_variables == 5 * 8 * 2 and small.problem.n_constraints < \
        qp.problem.n_constraints
    sol = solve_trajectory_qp(small)
    assert sol.status == "solved"
    cps = small.control_points(sol.x)
    np.testing.assert_array_equal(cps[held], quintic[held])
    np.testing.assert_allclose(cps, quintic, atol=1e-4)
    assert jerk_cost(cps, duration / pieces) == pytest.approx(720 * length**2 / duration**5,
                                                               rel=1e-5)
    assert np.abs(small.equality_residual(small.to_x(quintic))).max() < 1e-12


def test_held_pieces_give_a_flight_of_the_whole_program() -> None:
    """Held at another flight (the least-snap line), the free pieces' optimum meets every
    row of the whole program, continuity across the held pieces included, and costs
    between the quintic's (the whole program's optimum) and the least-snap line's; a
    flight that leaves its corridor where it is held has no such program."""
    length, duration, pieces = 100.0, 20.0, 8
    qp, snap, held, small = _held_line(_min_snap_control_points, [1, 2, 6])
    cps = small.control_points(solve_trajectory_qp(small).x)
    np.testing.assert_array_equal(cps[held], snap[held])
    p = qp.problem
    s = p.b - p.A @ qp.to_x(cps)
    assert np.abs(s[: p.n_zero]).max() < 1e-7
    assert s[p.n_zero : p.n_zero + p.n_nonneg].min() > -1e-7
    h = duration / pieces
    assert 720 * length**2 / duration**5 < jerk_cost(cps, h) < jerk_cost(snap, h)
    away = snap.copy()
    away[0, 2, :, 1] += 5000.0  # far outside the corridor (and the bounds)
    assert hold_pieces(qp, held, away) is None
    assert hold_pieces(qp, np.zeros_like(held), snap) is qp


@pytest.mark.parametrize(("over", "holds"), [(5e-7, True), (1e-5, False)])
def test_a_held_piece_may_pass_its_speed_limit_by_the_solver_s_tolerance_only(
        over: float, holds: bool) -> None:
    """The quintic held on its fastest pieces, with the speed limit set so that the
    fastest held point passes it by ``over`` of the limit: held within 1e-6 of it (what a
    solved and projected flight may be over), refused beyond."""
    length, duration, pieces = 100.0, 20.0, 8
    quintic = _quintic_control_points(length, duration, pieces)
    h = duration / pieces
    speeds = np.linalg.norm(np.diff(quintic, axis=2), axis=3) * 7 / h  # hull points, m/s
    held = np.zeros((1, pieces), dtype=bool)
    held[0, [3, 4]] = True  # the middle: the fastest
    top = float(speeds[held].max())
    assert top > float(speeds[~held].max())
    prob = replace(_line_problem(length, duration, pieces), max_speed=top / (1.0 + over))
    qp = build_trajectory_qp(prob)
    assert (hold_pieces(qp, held, quintic) is not None) == holds


def test_speed_cone_binds_and_holds() -> None:
    # the quintic peaks at 1.875 L / T = 7.5 m/s; with a 6 m/s limit the optimum must slow down
    length, duration, pieces = 80.0, 20.0, 10
    prob = _line_problem(length, duration, pieces)
    prob = TrajectoryProblem(**{**prob.__dict__, "max_speed": 6.0})
    qp = build_trajectory_qp(prob)
    sol = solve_trajectory_qp(qp)
    cps = qp.control_points(sol.x)
    h = duration / pieces
    vcp = 7 * np.diff(cps[0], axis=1) / h
    assert np.linalg.norm(vcp, axis=-1).max() <= 6.0 * (1 + 1e-6)
    assert jerk_cost(cps, h) > 720 * length**2 / duration**5


@pytest.mark.parametrize("drone", [0, 9, 12])
def test_a_finer_grid_never_costs_more_than_the_coarse_one(drone: int) -> None:
    # Splitting every piece in two keeps the coarse optimum feasible (the halves lie in the
    # same corridors, their derivative control points in the hulls of the coarse ones): the
    # fine optimum can only be cheaper, and the solver must find it on the long fine grid
    # (with the cost normalised as it was before, these stalled at 200 iterations).  The fine
    # programs end "almost solved" on some drones, up to 0.6 % above the coarse optimum:
    # that is the accuracy asserted, 1 %.
    import swarmsync as ss
    from swarmsync.decomposition import subproblem
    from swarmsync.generate import generate_scenario

    res = ss.plan_detailed(generate_scenario("dense", drones=16, goals=3, zones=30, seed=67))
    coarse = replace(subproblem(res.problem, [drone]), final_piece=None, jerk_reference=None)
    g = coarse.grid
    fine = replace(coarse, grid=TimeGrid(g.arrival_time,
                                         np.linspace(0.0, g.arrival_time, 2 * g.n_pieces + 1),
                                         np.repeat(g.segment, 2, axis=1)),
                   pace=np.repeat(coarse.pace, 2, axis=1))
    costs = []
    for prob in (coarse, fine):
        qp = build_trajectory_qp(prob)
        sol = solve_trajectory_qp(qp)
        assert sol.status == "solved", sol.raw_status
        costs.append(jerk_cost(qp.control_points(sol.x), prob.grid.piece_duration))
    assert costs[1] <= costs[0] * 1.01


def _dense_fine_program(monkeypatch: pytest.MonkeyPatch | None = None,
                        cap: float | None = None) -> tuple[TrajectoryProblem, TrajectoryQP]:
    """Drone 6 of the dense scenario of seed 1 on a grid twice as fine (a long grid of short
    pieces: a large jerk Hessian), built with the Hessian cap ``cap`` (default: the
    module's); planned and posed on minimum jerk alone (``acceleration_weight=0``: the
    squared acceleration in the cost makes the program better conditioned, and the
    uncapped one then solves)."""
    import swarmsync as ss
    from swarmsync import trajopt
    from swarmsync.decomposition import subproblem
    from swarmsync.generate import generate_scenario

    res = ss.plan_detailed(generate_scenario("dense", drones=16, goals=3, zones=30, seed=1),
                           ss.PlannerOptions(acceleration_weight=0.0))
    coarse = replace(subproblem(res.problem, [6]), final_piece=None, jerk_reference=None)
    g = coarse.grid
    fine = replace(coarse, grid=TimeGrid(g.arrival_time,
                                         np.linspace(0.0, g.arrival_time, 2 * g.n_pieces + 1),
                                         np.repeat(g.segment, 2, axis=1)),
                   pace=np.repeat(coarse.pace, 2, axis=1))
    if cap is not None and monkeypatch is not None:
        monkeypatch.setattr(trajopt, "_HESSIAN_CAP", cap)
    return fine, build_trajectory_qp(fine)


def test_the_hessian_cap_solves_a_fine_grid_that_runs_out_of_iterations(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Uncapped, the fine grid's jerk Hessian swamps the unit-scale rows: without iterative
    # refinement (the planner's default) the solver stalls or runs out of iterations, and
    # it takes refinement and equilibration, or several retries, to get an answer.  Capped,
    # the same program (its cost scaled) is solved without refinement, to the same cost.
    from swarmsync.pipeline import PlannerOptions

    opt = PlannerOptions().solver
    assert not opt.refine
    fine, uncapped = _dense_fine_program(monkeypatch, cap=np.inf)
    assert uncapped.problem.cost_unit == 1.0
    h = fine.grid.piece_duration
    costs = []
    assert solve_trajectory_qp(uncapped, opt).raw_status in ("MaxIterations",
                                                            "InsufficientProgress")
    for settings in (replace(opt, refine=True), replace(opt, refine=True, equilibrate=True)):
        sol = solve_trajectory_qp(uncapped, settings)
        if sol.x is not None:
            costs.append(jerk_cost(uncapped.control_points(sol.x), h))
    assert costs
    monkeypatch.undo()
    _, capped = _dense_fine_program()
    assert capped.problem.cost_unit < 1.0
    assert abs(capped.problem.P.data).max() <= 5e7 * (1 + 1e-12)
    sol = solve_trajectory_qp(capped, opt)
    assert sol.raw_status == "Solved" and sol.iterations < 40
    assert jerk_cost(capped.control_points(sol.x), h) == pytest.approx(min(costs), rel=1e-3)


def test_the_planners_solve_walks_its_retries_after_a_stall(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # A stall is retried with refinement, then with every cone, then with equilibration
    # toggled; the first setting that solves gives the answer.  A proof of infeasibility is
    # not retried.
    from swarmsync import pipeline
    from swarmsync.pipeline import PlannerOptions, _retries, _solve_one
    from swarmsync.solvers import ConeSolution

    lazy = replace(PlannerOptions().solver, cone_rounds=3)
    ladder = _retries(lazy)
    assert [(s.refine, s.cone_rounds, s.equilibrate) for s in ladder] == [
        (True, 3, False), (True, 0, False), (True, 0, True)]
    assert [s.cone_rounds for s in _retries(replace(lazy, cone_rounds=0, refine=True))] == [0]
    _, qp = _dense_fine_program()
    real = pipeline.solve_trajectory_qp
    optimum = real(qp, replace(lazy, refine=True))
    seen: list[tuple[bool, int]] = []

    def scripted(outcomes: list[str]):  # type: ignore[no-untyped-def]
        def solve(qp_: TrajectoryQP, solver):  # type: ignore[no-untyped-def]
            seen.append((solver.refine, solver.cone_rounds))
            raw = outcomes[len(seen) - 1]
            if raw == "Solved":
                return optimum
            return ConeSolution("infeasible" if "Infeasible" in raw else "failed", None,
                                0.0, 7, 0.0, raw)
        return solve

    monkeypatch.setattr(pipeline, "trajectory_qp_solves",
                        as_solves(scripted(["InsufficientProgress", "NumericalError", "Solved"])))
    cps, iterations, stalled = _solve_one(qp, PlannerOptions(solver=lazy))
    assert cps is not None and not stalled
    assert seen == [(False, 3), (True, 3), (True, 0)]
    assert iterations == 14 + optimum.iterations
    seen.clear()
    monkeypatch.setattr(pipeline, "trajectory_qp_solves",
                        as_solves(scripted(["PrimalInfeasible"])))
    cps, _, stalled = _solve_one(qp, PlannerOptions(solver=lazy))
    assert cps is None and not stalled and len(seen) == 1
    seen.clear()
    monkeypatch.setattr(pipeline, "trajectory_qp_solves",
                        as_solves(scripted(["NumericalError"] * 4)))
    cps, _, stalled = _solve_one(qp, PlannerOptions(solver=lazy))
    assert cps is None and stalled and len(seen) == 4


def test_no_corridor_row_is_imposed_twice_yet_every_control_point_meets_its_corridor() -> None:
    """A piece's first control point is the one before's last (C0): inside one corridor it
    gets no rows of its own, so no corridor row appears twice (the two points taken as one);
    the optimum still has every control point of every piece in that piece's corridor, on a
    path that turns (two corridors, and a junction in both)."""
    path = [np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 50.0]])]
    cor = build_corridors(path, np.array([1.0]), np.zeros((0, 2)), np.zeros(0),
                          (-1000, -1000, 1000, 1000), 0.0)
    lengths = np.linalg.norm(np.diff(path[0], axis=0), axis=1)
    pieces, duration = 8, 30.0
    grid = TimeGrid(duration, np.linspace(0, duration, pieces + 1),
                    allocate_pieces(lengths, pieces)[None])
    prob = TrajectoryProblem(starts=path[0][:1], arrivals=path[0][-1:], grid=grid,
                             corridors=cor, degree=5, max_speed=50.0, max_acceleration=50.0,
                             bounds=(-1000, -1000, 1000, 1000))
    qp = build_trajectory_qp(prob)
    p = qp.problem
    idx = np.arange(int(np.prod(qp.shape))).reshape(qp.shape)
    same = idx.copy()
    same[0, 1:, 0] = idx[0, :-1, -1]  # X[k + 1, 0] is X[k, n]
    alias = np.empty(idx.size, dtype=np.int64)
    alias[idx.ravel()] = same.ravel()
    rows = p.A[p.n_zero : p.n_zero + p.n_nonneg].tocsr()
    seen = set()
    for r in range(rows.shape[0]):
        lo, hi = rows.indptr[r], rows.indptr[r + 1]
        cols = alias[rows.indices[lo:hi]]
        order = np.argsort(cols)
        key = (tuple(cols[order]), tuple(np.round(rows.data[lo:hi][order], 12)),
               round(float(p.b[p.n_zero + r]), 12))
        assert key not in seen
        seen.add(key)
    # a first control point has rows where its piece enters a new corridor, and only there
    per_column = np.diff(rows.tocsc().indptr)
    seg = grid.segment[0]
    for k in range(1, pieces):
        own_rows = per_column[idx[0, k, 0]].sum()
        assert (own_rows > 0) == (seg[k] != seg[k - 1])
    sol = solve_trajectory_qp(qp)
    assert sol.status == "solved"
    cps = qp.control_points(sol.x)[0]  # (K, n + 1, 2)
    for k in range(pieces):
        c = cor[0]
        s = grid.segment[0, k]
        assert (c.A[s] @ cps[k].T <= c.b[s][:, None] + 1e-6).all()
