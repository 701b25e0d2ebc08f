"""The solver adapter: cones generated lazily give the optimum of the whole problem."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

from swarmsync.safe_corridors import build_corridors
from swarmsync.solvers import (
    LinearRelaxation,
    SolverOptions,
    rows_of,
    solve_cone_problem,
    solve_lp,
)
from swarmsync.timing import TimeGrid, allocate_pieces
from swarmsync.trajopt import (
    LIKELY_PACE,
    TrajectoryProblem,
    build_trajectory_qp,
    solve_trajectory_qp,
)

LAZY = SolverOptions(cone_rounds=3)
ALL = SolverOptions(cone_rounds=0)


def _line(length: float, duration: float, pieces: int, max_speed: float,
          pace: np.ndarray | None = None) -> TrajectoryProblem:
    """A rest-to-rest flight along a straight 2 m wide corridor (degree 5)."""
    a, b = np.array([0.0, 0.0]), np.array([length, 0.0])
    cor = build_corridors([np.vstack([a, b])], np.array([1.0]), np.zeros((0, 2)), np.zeros(0),
                          (-1000, -1000, 1000, 1000), 0.0)
    grid = TimeGrid(duration, np.linspace(0, duration, pieces + 1),
                    allocate_pieces(np.array([length]), pieces)[None])
    return TrajectoryProblem(starts=a[None], arrivals=b[None], grid=grid, corridors=cor,
                             degree=5, max_speed=max_speed, max_acceleration=50.0,
                             bounds=(-1000, -1000, 1000, 1000), pace=pace)


def _peak_speed(qp, x: np.ndarray, h: float) -> float:
    cps = qp.control_points(x)
    return float(np.linalg.norm(5 * np.diff(cps[0], axis=1) / h, axis=-1).max())


def test_lazy_cones_find_the_optimum_with_every_cone() -> None:
    # the quintic peaks at 1.875 L / T = 7.5 m/s: without cones the first solve breaks the
    # 6 m/s limit, so the lazy solve must add cones and end on the constrained optimum
    length, duration, pieces = 80.0, 20.0, 10
    qp = build_trajectory_qp(_line(length, duration, pieces, max_speed=6.0))
    h = duration / pieces
    p = qp.problem
    free = replace(p, A=p.A[: p.n_zero + p.n_nonneg].tocsc(), b=p.b[: p.n_zero + p.n_nonneg],
                   n_soc3=0)
    loose = solve_cone_problem(free, ALL)
    assert _peak_speed(qp, loose.x, h) == pytest.approx(7.5, rel=1e-3)

    full, lazy = solve_cone_problem(p, ALL), solve_cone_problem(p, LAZY)
    assert full.status == lazy.status == "solved"
    assert lazy.objective == pytest.approx(full.objective, rel=1e-6)
    assert np.abs(lazy.x - full.x).max() < 1e-5
    assert _peak_speed(qp, lazy.x, h) <= 6.0 * (1 + 1e-6)
    assert lazy.iterations > loose.iterations  # more than the one relaxed solve


def test_a_limit_no_flight_can_meet_is_infeasible_lazily_too() -> None:
    # 80 m in 20 s needs 4 m/s on average: a 3 m/s limit cannot be met, whatever the cones
    # a relaxation leaves out
    qp = build_trajectory_qp(_line(80.0, 20.0, 10, max_speed=3.0))
    assert solve_cone_problem(qp.problem, ALL).status == "infeasible"
    assert solve_cone_problem(qp.problem, LAZY).status == "infeasible"


def test_likely_cones_are_the_speed_cones_of_fast_pieces() -> None:
    limit = 8.0
    pace = np.array([[1.0, 2.0, 4.5, 5.0, 4.0, 1.0]])  # m/s: only piece 3 is fast
    assert (pace[0] >= LIKELY_PACE * limit).tolist() == [False, False, False, True, False, False]
    qp = build_trajectory_qp(_line(60.0, 12.0, 6, max_speed=limit, pace=pace))
    likely, n_speed = qp.likely_cones, qp.counts["speed"]
    assert likely is not None and len(likely) == qp.problem.n_soc3
    assert not likely[n_speed:].any()  # no acceleration cone
    # a middle piece of degree 5 has 5 velocity control points, the first shared with the
    # piece before (one cone for both): 4 cones of its own
    assert likely.sum() == 4
    every = build_trajectory_qp(_line(60.0, 12.0, 6, max_speed=limit,
                                      pace=np.full((1, 6), limit)))
    assert every.likely_cones[:n_speed].all() and not every.likely_cones[n_speed:].any()
    # seeded with the cones of a piece that does not bind, the optimum is still the same
    full = solve_trajectory_qp(qp, ALL)
    lazy = solve_trajectory_qp(qp, LAZY)
    assert lazy.objective == pytest.approx(full.objective, rel=1e-6)


def test_a_pace_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(ValueError, match="pace must be"):
        build_trajectory_qp(_line(60.0, 12.0, 6, max_speed=8.0, pace=np.ones((1, 5))))


def test_rows_of_keeps_the_rows_asked_for() -> None:
    rng = np.random.default_rng(3)
    a = sp.random(60, 25, density=0.2, format="csc", random_state=rng)
    rows = rng.random(60) < 0.4
    assert abs(rows_of(a, rows) - a.tocsr()[rows]).max() == 0.0
    assert rows_of(a, np.zeros(60, dtype=bool)).shape == (0, 25)


@pytest.mark.parametrize("bound", [-5.0, 39.0, 41.0, 60.0])
def test_the_linear_proof_of_infeasibility_agrees_with_the_simplex_method(
        monkeypatch, bound: float) -> None:
    """A straight corridor with no zones around (its rectangle reaches 40 m either side of
    the line) and a half-plane ``y >= bound`` on one piece: within 40 m it leaves room,
    beyond none, and the interior-point verdict is the simplex method's."""
    from swarmsync import solvers
    from swarmsync.solvers import linear_part_infeasible, solve_linear_part
    from swarmsync.trajopt import HalfPlanes

    prob = _line(80.0, 20.0, 10, max_speed=6.0)
    assert np.abs(prob.corridors[0].corners[0][:, 1]).max() == pytest.approx(40.0)
    planes = HalfPlanes(drone=np.array([0]), piece=np.array([4]),
                        normal=np.array([[0.0, 1.0]]), bound=np.full((1, 6), bound))
    qp = build_trajectory_qp(prob, halfplanes=planes)
    infeasible = bound > 40.0
    assert (solve_linear_part(qp.problem).status == "infeasible") == infeasible
    assert linear_part_infeasible(qp.problem) == infeasible
    monkeypatch.setattr(solvers, "_IPX_ROWS", 0)  # the interior-point method, whatever size
    assert linear_part_infeasible(qp.problem) == infeasible


def test_solve_lp_finds_the_vertex_of_a_small_program() -> None:
    # max x + y with x + 2y <= 4, 3x + y <= 6, x, y >= 0: the corner (8/5, 6/5)
    a = sp.csc_matrix(np.array([[1.0, 2.0], [3.0, 1.0]]))
    sol = solve_lp(-np.ones(2), a, np.full(2, -np.inf), np.array([4.0, 6.0]), np.zeros(2),
                   np.full(2, np.inf))
    assert sol.status == "optimal"
    assert sol.x is not None
    np.testing.assert_allclose(sol.x, [1.6, 1.2], atol=1e-9)
    assert sol.objective == pytest.approx(-2.8, abs=1e-9)
    # x + y >= 3 cannot hold with x + y <= 2
    rows = sp.csc_matrix(np.ones((2, 2)))
    none = solve_lp(np.zeros(2), rows, np.array([3.0, -np.inf]), np.array([np.inf, 2.0]),
                    np.zeros(2), np.full(2, np.inf))
    assert none.status == "infeasible"
    assert none.x is None


def test_a_relaxation_takes_rows_and_solves_again_from_its_basis() -> None:
    # the program above, then with x <= 1 (the optimum moves to (1, 1.5)), then with
    # x + y >= 3 (infeasible with both)
    a = sp.csc_matrix(np.array([[1.0, 2.0], [3.0, 1.0]]))
    lp = LinearRelaxation(-np.ones(2), a, np.full(2, -np.inf), np.array([4.0, 6.0]),
                          np.zeros(2), np.full(2, np.inf))
    np.testing.assert_allclose(lp.solve().x, [1.6, 1.2], atol=1e-9)
    lp.add_rows(sp.csr_matrix(np.array([[1.0, 0.0]])), np.array([-np.inf]), np.array([1.0]))
    sol = lp.solve()
    np.testing.assert_allclose(sol.x, [1.0, 1.5], atol=1e-9)
    assert sol.objective == pytest.approx(-2.5, abs=1e-9)
    lp.add_rows(sp.csr_matrix(np.ones((1, 2))), np.array([3.0]), np.array([np.inf]))
    assert lp.solve().status == "infeasible"


def test_devex_pricing_reaches_the_same_optimum_of_an_assignment() -> None:
    """An assignment of 60 drones to 80 slots with integer costs 1-5 (many equal-cost
    optima): with Devex pricing (its option set on HiGHS) the relaxation's optimum has the
    objective of the default pricing's, every drone takes one slot, no slot two, and the
    vertex is integral (the program is totally unimodular)."""
    rng = np.random.default_rng(4)
    n, m = 60, 80
    cost = rng.integers(1, 6, n * m).astype(float)
    rows = sp.vstack([sp.kron(sp.identity(n), np.ones((1, m))),
                      sp.kron(np.ones((1, n)), sp.identity(m))]).tocsc()
    lower, upper = np.concatenate([np.ones(n), np.zeros(m)]), np.ones(n + m)
    args = (cost, rows, lower, upper, np.zeros(n * m), np.ones(n * m))
    plain, devex = LinearRelaxation(*args), LinearRelaxation(*args, devex=True)
    weights = "simplex_dual_edge_weight_strategy"
    assert devex._h.getOptionValue(weights)[1] == 1 != plain._h.getOptionValue(weights)[1]
    a, b = plain.solve(), devex.solve()
    assert a.status == b.status == "optimal"
    assert b.objective == pytest.approx(a.objective, abs=1e-9)
    assert b.x is not None and np.abs(b.x - np.round(b.x)).max() < 1e-9
    x = np.round(b.x).reshape(n, m)
    assert (x.sum(axis=1) == 1).all() and (x.sum(axis=0) <= 1).all()
    assert float(cost @ b.x) == pytest.approx(b.objective, abs=1e-9)


def test_a_relaxation_solved_again_has_its_deadline_from_now() -> None:
    """HiGHS's time limit counts the run time of every solve so far: a relaxation solved
    again (after more rows) is given that time on top of what is left, so a deadline that
    leaves it enough is met, and one already past stops it."""
    import time

    from swarmsync.solvers import LinearRelaxation

    rng = np.random.default_rng(1)
    n, m = 300, 400  # an assignment of 300 to 400 slots: 120,000 columns
    cost = rng.uniform(1.0, 100.0, n * m)
    rows = sp.vstack([sp.kron(sp.identity(n), np.ones((1, m))),
                      sp.kron(np.ones((1, n)), sp.identity(m))]).tocsc()
    lower = np.concatenate([np.ones(n), np.zeros(m)])
    upper = np.ones(n + m)
    relaxation = LinearRelaxation(cost, rows, lower, upper, np.zeros(n * m), np.ones(n * m))
    first = relaxation.solve()
    assert first.status == "optimal"
    spent = relaxation._h.getRunTime()
    assert spent > 0.0
    # one more row (the first drone's cheapest choice ruled out): a few iterations, far less
    # than the first solve took, so half of that is enough
    best = int(np.argmin(cost[:m]))
    relaxation.add_rows(sp.csr_matrix(([1.0], ([0], [best])), shape=(1, n * m)),
                        np.zeros(1), np.zeros(1))
    again = relaxation.solve(time.perf_counter() + spent / 2)
    assert again.status == "optimal" and again.objective > first.objective
    # a deadline already past stops a fresh solve of the same program at once
    fresh = LinearRelaxation(cost, rows, lower, upper, np.zeros(n * m), np.ones(n * m))
    assert fresh.solve(time.perf_counter() - 1.0).status == "time_limit"
