"""RSFC: exact pruning, and the stepped normals that make crossings feasible."""

from __future__ import annotations

import itertools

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


@pytest.mark.parametrize("clearance", [0.02, 0.003])
def test_drones_starting_closer_than_the_margin_keep_offsets_their_starts_meet(
        clearance: float) -> None:
    """Two drones at rest 6 m + ``clearance`` apart (radii 3 m) at a bearing of 3.5 degrees,
    then flying apart.  The offset is their start distance (less than ``r_i + r_j`` plus
    the 0.1 m margin), which no direction of the 5-degree grid meets at the pinned start:
    the first piece's row is lowered to what the start gives along its normal, or, within
    a few millimetres of touching, turned along the start difference; never below 6 m.
    The other pieces' rows are as without pinned points."""
    m, a = 6, np.radians(3.5)
    start = (6.0 + clearance) * np.array([np.cos(a), np.sin(a)])
    rel = np.zeros((3, m, 2))
    rel[0, :3] = start
    rel[0, 3:] = start + np.linspace(0.0, 2.0, 3)[:, None] * [0.0, 1.0]
    rel[1] = rel[0, -1] + np.linspace(0.0, 5.0, m)[:, None] * [0.0, 1.0]
    rel[2] = rel[1, -1] + np.linspace(0.0, 5.0, m)[:, None] * [0.0, 1.0]
    cps = np.full((2, 3, m, 2), 500.0)
    cps[0] += rel
    square = np.array([[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]])
    corners = np.broadcast_to(square, (2, 3, 4, 2))
    pinned = np.zeros((3, m), dtype=bool)
    pinned[0, :3] = pinned[2, -3:] = True
    radii, bounds = np.array([3.0, 3.0]), (0.0, 0.0, 1000.0, 1000.0)

    def pinned_margins(c):
        along = np.einsum("kcd,kd->kc", rel[c.piece], c.normal)
        return np.where(pinned[c.piece], along, np.inf).min(axis=1) - c.offset

    blind = build_relative_constraints(cps, radii, corners, bounds)
    told = build_relative_constraints(cps, radii, corners, bounds, pinned=pinned)
    assert blind.offset[0] == pytest.approx(6.0 + clearance) and pinned_margins(blind)[0] < 0
    assert len(told) == 3 and pinned_margins(told).min() >= 0.0
    assert told.offset.min() >= 6.0
    assert told.offset[0] < blind.offset[0]
    np.testing.assert_array_equal(told.offset[1:], blind.offset[1:])
    np.testing.assert_array_equal(told.normal[1:], blind.normal[1:])


def _rectangle(rng: np.random.Generator) -> np.ndarray:
    """A random rectangle (4, 2): centre within 20 m, sides 1-60 m, any angle."""
    c, (w, h), a = rng.uniform(-20, 20, 2), rng.uniform(1, 60, 2), rng.uniform(0, np.pi)
    u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    return np.array([c - w * u / 2 - h * v / 2, c + w * u / 2 - h * v / 2,
                     c + w * u / 2 + h * v / 2, c - w * u / 2 + h * v / 2])


def test_wedge_room_is_the_linear_programs_optimum() -> None:
    """max over p = a - b (a, b in two rectangles) of min(n_a . p, n_b . p), by linprog over
    the convex weights of the corners, for random rectangles and every step size."""
    from scipy.optimize import linprog

    from swarmsync.relative_corridors import _directions, _wedge_room

    rng = np.random.default_rng(3)
    _, dirs = _directions(72)
    ci, cj = np.stack([_rectangle(rng) for _ in range(6)]), np.stack([_rectangle(rng)
                                                                      for _ in range(6)])
    room = _wedge_room(ci, cj, dirs, 9)
    for n in range(6):
        for shift in (-9, -4, 0, 3, 9):
            for d in rng.integers(0, 72, 3):
                n_a, n_b = dirs[(d - shift) % 72], dirs[d]
                # variables: 4 weights of a, 4 of b, t; maximise t <= n . (a - b)
                pts = np.vstack([ci[n], -cj[n]])  # (8, 2)
                rows = [np.append(-(pts @ nn), 1.0) for nn in (n_a, n_b)]
                eq = np.array([[1.0] * 4 + [0.0] * 4 + [0.0], [0.0] * 4 + [1.0] * 4 + [0.0]])
                res = linprog(np.append(np.zeros(8), -1.0), A_ub=np.array(rows), b_ub=[0, 0],
                              A_eq=eq, b_eq=[1, 1], bounds=[(0, None)] * 8 + [(None, None)])
                assert room[n, shift + 9, d] == pytest.approx(-res.fun, abs=1e-7)


def test_displacement_is_the_distance_to_the_half_plane_inside_the_corridor() -> None:
    """Against a dense sampling of the line n . p = offset inside the relative corridor (the
    hull of the corner differences), for points inside the corridor."""
    from scipy.spatial import ConvexHull

    from swarmsync.relative_corridors import _directions, _displacement, _edge_form

    rng = np.random.default_rng(5)
    _, dirs = _directions(72)
    for _ in range(4):
        ci, cj = _rectangle(rng), _rectangle(rng)
        hull = ConvexHull((ci[:, None, :] - cj[None, :, :]).reshape(-1, 2))
        eqs = hull.equations
        verts = hull.points[hull.vertices]
        w = rng.dirichlet(np.ones(len(verts)), 6)  # points inside the corridor
        rel = (w @ verts)[None]  # (1, 6, 2)
        normals, heights = _edge_form(ci[None], cj[None])
        got = _displacement(rel, dirs, np.array([6.1]), normals, heights)[0]
        t = np.linspace(-200, 200, 80001)
        for d in rng.integers(0, 72, 6):
            n, tang = dirs[d], np.array([-dirs[d, 1], dirs[d, 0]])
            line = 6.1 * n + t[:, None] * tang
            inside = line[(line @ eqs[:, :2].T + eqs[:, 2] <= 1e-9).all(axis=1)]
            if len(inside) == 0:
                assert np.isinf(got[d])
                continue
            far = max(0.0 if p @ n >= 6.1 else np.linalg.norm(inside - p, axis=1).min()
                      for p in rel[0])
            assert got[d] == pytest.approx(far, abs=0.01)


def test_no_overtaking_is_asked_in_a_lane_narrower_than_the_separation() -> None:
    """Two drones in one lane 4 m wide and a kilometre long (axis 7.5 degrees), where the
    reference has them overtake each other (drone 0 goes from 20 m behind to 20 m ahead).
    Every piece has room on its own for normals a little off the lane's normal (the lane is
    long), but two drones 6 m apart cannot swap ends of a 4 m lane: the normals keep one
    order all through (the sign of their component along the lane), and every junction's
    two half-planes meet inside the lane."""
    from swarmsync.relative_corridors import _directions, _wedge_room

    m, k_pc = 6, 12
    axis = np.array([np.cos(np.radians(7.5)), np.sin(np.radians(7.5))])
    side = np.array([-axis[1], axis[0]])
    along = np.linspace(-20.0, 20.0, k_pc * (m - 1) + 1)
    rel = np.stack([along[k * (m - 1) : k * (m - 1) + m] for k in range(k_pc)])  # (K, m)
    cps = np.zeros((2, k_pc, m, 2))
    cps[1] = 400.0 * axis + 0.5 * side
    cps[0] = cps[1] + rel[..., None] * axis - 1.0 * side
    lane = np.array([-2.0 * side, 1000 * axis - 2.0 * side, 1000 * axis + 2.0 * side,
                     2.0 * side])
    corners = np.broadcast_to(lane, (2, k_pc, 4, 2))
    rc = build_relative_constraints(cps, np.array([3.0, 3.0]), corners, (-10, -10, 1010, 200))
    assert len(rc) == k_pc
    order = np.sign(rc.normal @ axis)
    assert (order == order[0]).all() and (np.abs(rc.normal @ axis) > 0.05).all()
    _, dirs = _directions(72)
    step = 2 * np.pi / 72
    idx = np.round(np.arctan2(rc.normal[:, 1], rc.normal[:, 0]) / step).astype(int) % 72
    room = _wedge_room(corners[0, :1], corners[1, :1], dirs, 9)[0]
    for a, b in itertools.pairwise(idx):
        shift = (b - a + 36) % 72 - 36
        assert room[shift + 9, b] >= rc.offset[0]


def _lane_pair(entry_1: int, ahead: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two drones in one lane 4 m wide along x (the same rectangle) from piece 2 on; drone 1
    enters it on piece ``entry_1``; ``ahead`` is drone 0 minus drone 1 along the lane at
    every control point.  Returns the (2, K, m, 2) control points and (2, K, 4, 2) corners."""
    m, k_pc = 6, 14
    lane = np.array([[0.0, -2.0], [1000.0, -2.0], [1000.0, 2.0], [0.0, 2.0]])
    approach = np.array([[-100.0, -30.0], [0.0, -30.0], [0.0, 30.0], [-100.0, 30.0]])
    corners = np.empty((2, k_pc, 4, 2))
    corners[:] = lane
    corners[0, :2] = approach
    corners[1, :entry_1] = approach
    cps = np.zeros((2, k_pc, m, 2))
    for k in range(k_pc):
        x1 = 60.0 * k + 12.0 * np.arange(m)
        cps[1, k, :, 0] = x1
        cps[0, k, :, 0] = x1 + ahead[k * (m - 1) : k * (m - 1) + m]
    cps[..., 1] = 0.5
    cps[0, ..., 1] = -0.5
    return cps, corners


def test_in_a_lane_too_narrow_to_pass_the_first_drone_in_stays_ahead() -> None:
    """Two drones fly one lane 4 m wide (the same rectangle) that drone 1 enters a piece
    before drone 0; both leave it in that order.  The reference has drone 0 ahead for most
    of the lane (their least-jerk profiles overtake): the normals still keep drone 1 ahead
    on every piece in the lane, since neither can pass the other in it."""
    m, k_pc = 6, 14
    axis = np.array([1.0, 0.0])
    ahead = np.concatenate([np.linspace(-20.0, 20.0, 4 * (m - 1) + 1),
                            np.full((k_pc - 4) * (m - 1), 20.0)])  # drone 0 minus drone 1
    cps, corners = _lane_pair(1, ahead)
    rc = build_relative_constraints(cps, np.array([3.0, 3.0]), corners, (-200, -100, 1100, 100))
    in_lane = rc.piece >= 2
    assert in_lane.sum() >= 8
    # normal . (p0 - p1) >= offset with drone 1 ahead: the normal points backwards
    assert (rc.normal[in_lane] @ axis < 0.0).all()


def test_of_two_drones_entering_a_narrow_lane_together_the_one_ahead_there_stays_ahead(
) -> None:
    """Both drones enter the 4 m lane on piece 2; the reference has drone 1 ahead there and
    drone 0 ahead for most of the lane after (their profiles overtake).  The order at the
    entry is the one they can keep: the normals keep drone 1 ahead on every piece in the
    lane, not the reference's majority."""
    m, k_pc = 6, 14
    ahead = np.concatenate([np.linspace(-20.0, 20.0, 4 * (m - 1) + 1),
                            np.full((k_pc - 4) * (m - 1), 20.0)])
    cps, corners = _lane_pair(2, np.concatenate([np.full(2 * (m - 1), -20.0), ahead])[
        : k_pc * (m - 1) + 1])
    rc = build_relative_constraints(cps, np.array([3.0, 3.0]), corners, (-200, -100, 1100, 100))
    in_lane = rc.piece >= 2
    assert in_lane.sum() >= 8
    assert (rc.normal[in_lane] @ np.array([1.0, 0.0]) < 0.0).all()


def test_lane_reversals_are_the_pairs_whose_reference_overtakes_against_the_lane_order(
) -> None:
    """Drone 1 enters the lane a piece before drone 0: a reference with drone 0 ahead in
    the lane is reversed, one with drone 1 ahead throughout is not."""
    from swarmsync.relative_corridors import lane_reversals

    m, k_pc = 6, 14
    n_c = k_pc * (m - 1) + 1
    bounds = (-200, -100, 1100, 100)
    radii = np.array([3.0, 3.0])
    overtakes, corners = _lane_pair(1, np.linspace(-20.0, 20.0, n_c))
    assert lane_reversals(overtakes, radii, corners, bounds) == [(0, 1)]
    in_order, _ = _lane_pair(1, np.full(n_c, -20.0))
    assert lane_reversals(in_order, radii, corners, bounds) == []


def test_normals_keep_to_the_axis_of_a_lane_too_narrow_to_pass_in() -> None:
    """Two drones in one lane 5.8 m wide (radii 3 m: no passing), each in a corridor of its
    own (collinear rectangles of two path segments), and references that close to within
    3 m of each other.  A normal at 70 degrees to the axis would meet the reference with
    less displacement, by using the lane's width, which a third drone in file could then
    not use as well; every normal stays within LANE_TILT of the axis."""
    from swarmsync.relative_corridors import LANE_TILT

    m, k_pc = 6, 12
    lane0 = np.array([[0.0, -2.9], [1000.0, -2.9], [1000.0, 2.9], [0.0, 2.9]])
    lane1 = np.array([[-200.0, -2.9], [800.0, -2.9], [800.0, 2.9], [-200.0, 2.9]])
    corners = np.empty((2, k_pc, 4, 2))
    corners[0], corners[1] = lane0, lane1
    ahead = np.concatenate([np.linspace(-15.0, 3.0, 6 * (m - 1) + 1),
                            np.linspace(3.0, -15.0, 6 * (m - 1) + 1)[1:]])
    cps = np.zeros((2, k_pc, m, 2))
    for k in range(k_pc):
        x1 = 100.0 + 50.0 * k + 10.0 * np.arange(m)
        cps[1, k, :, 0] = x1
        cps[0, k, :, 0] = x1 + ahead[k * (m - 1) : k * (m - 1) + m]
    cps[1, ..., 1], cps[0, ..., 1] = 1.0, -1.0
    rc = build_relative_constraints(cps, np.array([3.0, 3.0]), corners, (-300, -100, 1100, 100))
    assert len(rc) == k_pc
    assert (np.abs(rc.normal[:, 0]) >= np.cos(np.radians(LANE_TILT)) - 1e-9).all()
    assert (rc.normal[:, 0] < 0).all()  # drone 0 behind, as the reference has it


def test_normal_scores_are_the_least_margin_over_the_control_points() -> None:
    """Each direction's score is the least of its dot products with the piece's relative
    control points, computed one by one."""
    from swarmsync.relative_corridors import _directions, normal_scores

    rng = np.random.default_rng(5)
    rel = rng.normal(size=(50, 6, 2)) * 20.0
    _, dirs = _directions(72)
    expected = np.array([[min(float(d @ c) for c in piece) for d in dirs] for piece in rel])
    np.testing.assert_allclose(normal_scores(rel, dirs), expected, rtol=0, atol=1e-12)


def test_the_direction_sequences_are_the_least_cost_ones_chain_by_chain() -> None:
    """Chains of different lengths solved together: each gets a sequence of least total cost
    (piece costs plus step costs) among every sequence whose steps are at most ``max_step``
    (cyclically), found by enumeration; step costs on some chains only."""
    from itertools import product

    from swarmsync.relative_corridors import _viterbi

    rng = np.random.default_rng(7)
    n_dir, max_step = 6, 1
    shifts = np.arange(-max_step, max_step + 1)
    costs = [rng.random((n, n_dir)) for n in (1, 4, 2, 5, 3)]
    steps: list[np.ndarray | None] = [None, rng.random((3, 3, n_dir)), None,
                                      np.where(rng.random((4, 3, n_dir)) < 0.3, 1e6, 0.0), None]

    def total(c: int, seq: tuple[int, ...]) -> float:
        value = sum(costs[c][k, d] for k, d in enumerate(seq))
        for k in range(1, len(seq)):
            shift = (seq[k] - seq[k - 1] + n_dir // 2) % n_dir - n_dir // 2
            if abs(shift) > max_step:
                return np.inf
            if steps[c] is not None:
                value += steps[c][k - 1, int(np.flatnonzero(shifts == shift)[0]), seq[k]]
        return value

    found = _viterbi(costs, max_step, steps)
    for c, seq in enumerate(found):
        assert len(seq) == len(costs[c])
        best = min(total(c, s) for s in product(range(n_dir), repeat=len(costs[c])))
        assert total(c, tuple(int(d) for d in seq)) == pytest.approx(best, abs=1e-12)


def test_candidates_given_by_the_caller_are_the_pieces_constrained() -> None:
    """The candidate pieces a caller passes are used as they are: the fleet's own give the
    same constraints and lane reversals as computing them, and none give none."""
    from swarmsync.relative_corridors import corridor_boxes, lane_reversals

    m, k_pc = 6, 14
    bounds = (-200, -100, 1100, 100)
    radii = np.array([3.0, 3.0])
    cps, corners = _lane_pair(1, np.linspace(-20.0, 20.0, k_pc * (m - 1) + 1))
    own = candidate_pieces(corridor_boxes(corners, bounds), radii)
    assert len(own[0]) > 0
    computed = build_relative_constraints(cps, radii, corners, bounds)
    given = build_relative_constraints(cps, radii, corners, bounds, candidates=own)
    for name in ("i", "j", "piece", "normal", "offset"):
        assert np.array_equal(getattr(given, name), getattr(computed, name))
    assert lane_reversals(cps, radii, corners, bounds, candidates=own) == [(0, 1)]
    none = tuple(a[:0] for a in own)
    assert len(build_relative_constraints(cps, radii, corners, bounds, candidates=none)) == 0
    assert lane_reversals(cps, radii, corners, bounds, candidates=none) == []
