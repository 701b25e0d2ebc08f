"""RSFC: exact pruning, and the stepped normals that make crossings feasible."""

from __future__ import annotations

import numpy as np
import pytest

from swarmsync.relative_corridors import build_relative_constraints, candidate_pieces
from swarmsync.safe_corridors import build_corridors
from swarmsync.timing import TimeGrid, allocate_pieces
from swarmsync.trajopt import TrajectoryProblem, build_trajectory_qp, solve_trajectory_qp

BOUNDS = (-50.0, -100.0, 350.0, 100.0)


def _head_on(offset: float = 0.0, pieces: int = 16) -> TrajectoryProblem:
    """Two drones trade ends of one 300 m line (optionally offset sideways): a head-on swap."""
    starts = np.array([[0.0, 0.0], [300.0, offset]])
    arrivals = np.array([[300.0, 0.0], [0.0, offset]])
    paths = [np.vstack([starts[i], arrivals[i]]) for i in range(2)]
    cor = build_corridors(paths, np.array([3.0, 3.0]), np.zeros((0, 2)), np.zeros(0), BOUNDS, 0.25)
    seg = np.stack([allocate_pieces(np.array([300.0]), pieces)] * 2)
    grid = TimeGrid(40.0, np.linspace(0, 40.0, pieces + 1), seg)
    return TrajectoryProblem(starts=starts, arrivals=arrivals, grid=grid, corridors=cor,
                             degree=7, max_speed=15.0, max_acceleration=4.0, bounds=BOUNDS)


def _corners(prob: TrajectoryProblem) -> np.ndarray:
    return np.stack([prob.corridors[i].corners[prob.grid.segment[i]] for i in range(2)])


def _min_distance(cps: np.ndarray, grid: TimeGrid) -> float:
    from swarmsync.bezier import BezierTrajectory

    t = np.linspace(0, grid.arrival_time, 4001)
    a = BezierTrajectory(grid.breaks, cps[0]).evaluate(t)
    b = BezierTrajectory(grid.breaks, cps[1]).evaluate(t)
    return float(np.linalg.norm(a - b, axis=1).min())


def _solve(prob: TrajectoryProblem, strategy: str) -> np.ndarray | None:
    qp0 = build_trajectory_qp(prob)
    initial = qp0.control_points(solve_trajectory_qp(qp0).x)
    rel = build_relative_constraints(initial, np.array([3.0, 3.0]), _corners(prob), prob.bounds,
                                     strategy=strategy)
    qp = build_trajectory_qp(prob, rel)
    sol = solve_trajectory_qp(qp)
    return None if sol.x is None else qp.control_points(sol.x)


def test_initial_trajectories_of_a_head_on_swap_collide() -> None:
    prob = _head_on()
    qp0 = build_trajectory_qp(prob)
    initial = qp0.control_points(solve_trajectory_qp(qp0).x)
    assert _min_distance(initial, prob.grid) < 1e-6


def test_stepped_normals_separate_a_head_on_swap() -> None:
    prob = _head_on()
    cps = _solve(prob, "stepped")
    assert cps is not None
    assert _min_distance(cps, prob.grid) >= 6.0 - 1e-6


def test_relative_position_normals_make_the_swap_infeasible() -> None:
    # the measured alternative of the module docstring: the normal along the initial relative
    # position flips by 180 degrees at the crossing, and the junction control point cannot
    # satisfy both half-planes
    assert _solve(_head_on(), "relative-position") is None


@pytest.mark.parametrize("offset", [2.0, -4.0, 5.9])
def test_near_miss_swaps_are_separated_on_the_side_they_pass(offset: float) -> None:
    prob = _head_on(offset)
    cps = _solve(prob, "stepped")
    assert cps is not None
    assert _min_distance(cps, prob.grid) >= 6.0 - 1e-6
    # drone 2 passes on the side it started on: its lateral offset keeps its sign mid-flight
    mid = cps[1, prob.grid.n_pieces // 2, 0, 1] - cps[0, prob.grid.n_pieces // 2, 0, 1]
    assert np.sign(mid) == np.sign(offset)


def test_corridors_far_apart_need_no_constraints() -> None:
    boxes = np.array([[[0, 0, 10, 10]], [[16.5, 0, 30, 10]], [[15, 0, 20, 5]]], dtype=float)
    i, j, _k = candidate_pieces(boxes, np.array([3.0, 3.0, 3.0]))
    pairs = set(zip(i.tolist(), j.tolist(), strict=True))
    assert (0, 1) not in pairs  # 6.5 m apart along x: separated whatever the drones do
    assert (0, 2) in pairs and (1, 2) in pairs


def test_stepped_normals_meet_the_pinned_control_points() -> None:
    """Drone 0 passes 3 m beside drone 1, then its last three control points of the piece
    (fixed by the arrival manoeuvre, like the whole last piece) sit at (5, -32) relative to
    it.  The reference's best direction for that piece, (1, 0), puts those fixed points
    1.1 m inside the offset: a program infeasible by construction.  Told which points are
    pinned, the normals meet them on every piece."""
    m = 6
    rel = np.zeros((3, m, 2))
    rel[0] = np.linspace([20.0, 10.0], [3.0, 0.0], m)
    rel[1, :3] = [3.0, 0.0]
    rel[1, 3:] = [5.0, -32.0]
    rel[2] = np.linspace([5.0, -32.0], [5.0, -40.0], m)
    cps = np.full((2, 3, m, 2), 500.0)
    cps[0] += rel
    square = np.array([[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]])
    corners = np.broadcast_to(square, (2, 3, 4, 2))
    pinned = np.zeros((3, m), dtype=bool)
    pinned[0, :3] = pinned[1, -3:] = pinned[2] = True
    radii, bounds = np.array([3.0, 3.0]), (0.0, 0.0, 1000.0, 1000.0)

    def pinned_margins(c):  # least margin of the pinned relative points, per constraint
        along = np.einsum("kcd,kd->kc", rel[c.piece], c.normal)
        return np.where(pinned[c.piece], along, np.inf).min(axis=1) - c.offset

    blind = build_relative_constraints(cps, radii, corners, bounds)
    assert pinned_margins(blind).min() < -1.0
    told = build_relative_constraints(cps, radii, corners, bounds, pinned=pinned)
    assert len(told) == 3 and pinned_margins(told).min() > 0.0
