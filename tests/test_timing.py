"""The time grid: piece allocation and deconfliction of shared passages."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from factories import lane_queue
from swarmsync import timing
from swarmsync.timing import (
    TimeGrid,
    _passage_times,
    _smooth_passage_times,
    allocate_pieces,
    deconflict_waypoints,
    flown_passage_times,
)

R = np.array([3.0, 3.0])
CRUISE, VMAX = 6.0, 10.0


def _grid(paths: list[np.ndarray], pieces: int, duration: float) -> TimeGrid:
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    seg = np.stack([allocate_pieces(s, pieces, last=2) for s in lengths])
    return TimeGrid(duration, np.linspace(0.0, duration, pieces + 1), seg)


def _passage(paths: list[np.ndarray], grid: TimeGrid, d: int, point: np.ndarray) -> float:
    """Smooth-model time [s] at which drone ``d`` passes the point of its path nearest ``point``."""
    p = paths[d]
    lengths = np.linalg.norm(np.diff(p, axis=0), axis=1)
    best = (np.inf, 0, 0.0)
    for k in range(len(p) - 1):
        u = p[k + 1] - p[k]
        f = float(np.clip((point - p[k]) @ u / (u @ u), 0.0, 1.0))
        dist = float(np.linalg.norm(p[k] + f * u - point))
        if dist < best[0]:
            best = (dist, k, f)
    counts = np.bincount(grid.segment[d], minlength=len(p) - 1)
    return float(_smooth_passage_times(counts, lengths, np.array([best[1]]),
                                       np.array([best[2]]), grid.piece_duration)[0])


def _crossing_paths() -> list[np.ndarray]:
    """Two paths crossing at a shallow angle at (300, 300), in the middle of a segment (no
    shared waypoint), both drones reaching it at mid-flight."""
    a = np.array([[0.0, 280.0], [600.0, 320.0], [620.0, 320.0]])
    b = np.array([[0.0, 320.0], [600.0, 280.0], [620.0, 280.0]])
    return [a, b]


def test_crossing_passages_are_staggered() -> None:
    """Two drones scheduled through the same point at the same instant pass it at least
    (r_i + r_j) / cruise_speed plus one piece apart after deconfliction."""
    paths = _crossing_paths()
    grid = _grid(paths, 60, 120.0)
    x = np.array([300.0, 300.0])
    before = abs(_passage(paths, grid, 0, x) - _passage(paths, grid, 1, x))
    assert before < 1.0  # symmetric paths: a collision course
    new, moved = deconflict_waypoints(paths, grid, R, CRUISE, VMAX)
    assert moved >= 1
    need = (R[0] + R[1]) / CRUISE + grid.piece_duration
    after = abs(_passage(paths, new, 0, x) - _passage(paths, new, 1, x))
    assert after >= need - 1e-6


def test_merging_drones_do_not_overtake_in_a_shared_lane() -> None:
    """Two drones sharing one lane keep their time gap along all of it.

    Drone 1 enters the lane 4 s after drone 0 but, with the longer path, flies it faster and
    would leave it 4 s before: the passages through both ends are far enough apart, yet it
    overtakes inside the lane (where corridors are slivers, no normal sequence allows that).
    """
    lane = np.array([[300.0, 300.0], [450.0, 300.0]])
    a = np.vstack([[100.0, 300.0], lane, [650.0, 320.0], [660.0, 320.0]])
    b = np.vstack([[40.0, 460.0], lane, [700.0, 100.0], [710.0, 100.0]])
    paths = [a, b]
    grid = _grid(paths, 60, 120.0)
    new, _ = deconflict_waypoints(paths, grid, R, CRUISE, VMAX)
    need = (R[0] + R[1]) / CRUISE + grid.piece_duration
    gaps = [_passage(paths, new, 1, x) - _passage(paths, new, 0, x)
            for x in np.linspace(lane[0], lane[1], 7)]
    assert min(abs(g) for g in gaps) >= need - 1e-6
    assert np.all(np.sign(gaps) == np.sign(gaps[0]))


def _closest_in_lane(paths: list[np.ndarray], grid: TimeGrid, radii: np.ndarray,
                     cruise: float) -> float:
    """Least gap [s], over pairs and points of the shared lane (segment 1 of every path), of
    the smooth-model passage times, less the pair's ``(r_i + r_j) / cruise``: negative when
    two drones are in the same place at the same time."""
    f = np.linspace(0.0, 1.0, 51)
    times = []
    for d, p in enumerate(paths):
        counts = np.bincount(grid.segment[d], minlength=len(p) - 1)
        lengths = np.linalg.norm(np.diff(p, axis=0), axis=1)
        times.append(_smooth_passage_times(counts, lengths, np.ones(len(f), int), f,
                                           grid.piece_duration))
    return min(float(np.abs(times[i] - times[j]).min()) - (radii[i] + radii[j]) / cruise
               for i, j in itertools.combinations(range(len(paths)), 2))


def test_repair_sweeps_find_a_slot_the_prioritised_pass_left_taken() -> None:
    """Five drones queue through one lane: taken longest path first, the last ones find no
    slot, and two pairs are scheduled in the same place at the same time; rescheduling every
    drone against all the others (repair sweeps) separates every pair."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0)
    passed, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0)
    assert _closest_in_lane(paths, passed, radii, 10.0) < 0
    repaired, moved = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3)
    assert _closest_in_lane(paths, repaired, radii, 10.0) > 0
    assert moved >= 1 and repaired.n_pieces == grid.n_pieces
    for d in range(len(paths)):  # pieces are only moved between segments
        assert np.all(np.diff(repaired.segment[d]) >= 0)
    # the rounds started from the prioritised pass given (as the planner's second attempt
    # does) end where the whole call ends; and from another start, elsewhere
    resumed, moved_too = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3,
                                              prioritised=passed)
    np.testing.assert_array_equal(resumed.segment, repaired.segment)
    assert moved_too == moved
    other, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=1, prioritised=grid)
    swept_once, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=1)
    assert not np.array_equal(other.segment, swept_once.segment)
    # a call with the rounds hands out its prioritised pass: the grid of a call without
    # them (the planner's same-time attempt without the rounds, after one with them)
    seen: list[timing.TimeGrid] = []
    deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3, prioritised_out=seen)
    (pass_grid,) = seen
    np.testing.assert_array_equal(pass_grid.segment, passed.segment)
    assert not np.array_equal(pass_grid.segment, repaired.segment)


def test_a_poll_between_reschedules_can_end_the_deconfliction() -> None:
    """``poll`` runs while the close pairs are found (once a chunk of them: one here), once
    they are found, after every drone's reschedule and before each repair round (the
    planner's time budget): with nothing raised the grid is as without it; what it raises
    ends the call at once, in the prioritised pass too."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0)
    calls: list[int] = []
    counted, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3,
                                      poll=lambda: calls.append(1))
    plain, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3)
    np.testing.assert_array_equal(counted.segment, plain.segment)
    # one for the pairs' one chunk, one after the pairs, one after each of the five drones
    # of the pass, and for each round one before it and one after each drone
    rounds, rest = divmod(len(calls) - 7, 6)
    assert rest == 0 and 1 <= rounds <= 3

    def spent_at_third() -> None:
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("spent")

    calls.clear()
    with pytest.raises(RuntimeError, match="spent"):
        deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3, poll=spent_at_third)
    assert len(calls) == 3  # after the first drone of the prioritised pass: nothing more


def test_a_poll_between_chunks_of_close_pairs_can_end_their_search(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The close pairs are found in chunks of points (at 512 drones about 3 s in all):
    ``poll`` runs after each, the runs are the same with it, and what it raises ends the
    search there."""
    paths = lane_queue()
    radii = np.full(5, 3.0)
    step = 1.5
    pts, owner, segs, _, parts = timing._path_samples(paths, step)
    whole = timing._close_runs(paths, pts, owner, segs, parts, radii, step)
    monkeypatch.setattr(timing, "_RUN_CHUNK", 64)
    calls: list[int] = []
    chunked = timing._close_runs(paths, pts, owner, segs, parts, radii, step,
                                 poll=lambda: calls.append(1))
    assert len(calls) >= 3
    for a, b in zip(whole, chunked, strict=True):
        np.testing.assert_array_equal(a, b)

    def spent() -> None:
        calls.append(1)
        raise RuntimeError("spent")

    calls.clear()
    with pytest.raises(RuntimeError, match="spent"):
        timing._close_runs(paths, pts, owner, segs, parts, radii, step, poll=spent)
    assert len(calls) == 1


def test_a_poll_ends_the_deconfliction_on_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """On threads (large fleets) ``poll`` runs as the reschedules end: the grid is the
    serial one, and what it raises ends the call."""
    monkeypatch.setattr(timing, "_THREADED_DRONES", 1)
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0)
    calls: list[int] = []
    threaded, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, threads=2, sweeps=3,
                                       poll=lambda: calls.append(1))
    serial, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, threads=1, sweeps=3)
    np.testing.assert_array_equal(threaded.segment, serial.segment)
    assert len(calls) > 2

    def spent() -> None:
        if len(calls) > 1:
            raise RuntimeError("spent")
        calls.append(1)

    calls.clear()
    with pytest.raises(RuntimeError, match="spent"):
        deconflict_waypoints(paths, grid, radii, 10.0, 15.0, threads=2, sweeps=3, poll=spent)


def test_deconfliction_keeps_the_grid_valid_and_flyable() -> None:
    """Pieces are only moved: same total, every segment kept, none flown above 0.8 max_speed
    unless it already was, and a lone drone is never touched."""
    paths = _crossing_paths()
    grid = _grid(paths, 60, 120.0)
    new, _ = deconflict_waypoints(paths, grid, R, CRUISE, VMAX)
    h = grid.piece_duration
    for d, p in enumerate(paths):
        seg = new.segment[d]
        assert len(seg) == grid.n_pieces and np.all(np.diff(seg) >= 0)
        counts = np.bincount(seg, minlength=len(p) - 1)
        assert np.all(counts >= 1) and counts[-1] >= 2
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / (counts * h)
        old = np.linalg.norm(np.diff(p, axis=0), axis=1) / (
            np.bincount(grid.segment[d], minlength=len(p) - 1) * h)
        assert np.all((speed <= 0.8 * VMAX + 1e-9) | (speed <= old + 1e-9))
    _, moved = deconflict_waypoints(paths[:1], _grid(paths[:1], 60, 120.0), R[:1], CRUISE,
                                    VMAX)
    assert moved == 0


def _flight(path: np.ndarray, arc_at: np.ndarray, degree: int = 5) -> np.ndarray:
    """(K, degree + 1, 2) control points of a flight along ``path`` whose arc length is
    ``arc_at[c]`` at breakpoint ``c`` and linear in time within each piece (control points
    evenly spaced along straight stretches: a Bezier curve with such points moves at
    constant speed)."""
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    start = np.concatenate([[0.0], np.cumsum(lengths)])

    def at(s: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(lengths) - 1)
        return path[k] + ((s - start[k]) / lengths[k])[:, None] * (path[k + 1] - path[k])

    j = np.arange(degree + 1) / degree
    arcs = arc_at[:-1, None] + j[None, :] * np.diff(arc_at)[:, None]
    return np.stack([at(a) for a in arcs])


def test_flown_passage_times_are_those_of_the_flight() -> None:
    """A flight at 5 m/s along two segments passes each point at its arc length / 5, also
    where a piece of the first segment reaches past the waypoint (collinear segments: the
    corridors overlap), while the pieces' segments would put the waypoint at the breakpoint."""
    path = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    h = 2.0
    arc = 10.0 * np.arange(11)  # 10 pieces of 2 s, 10 m each
    cps = _flight(path, arc)
    pieces = np.array([0] * 6 + [1] * 4)  # the first six pieces in the first corridor
    seg, frac = np.array([0, 0, 1, 1, 1]), np.array([0.3, 1.0, 0.1, 0.5, 0.9])
    t = flown_passage_times(cps, path, pieces, seg, frac, h)
    assert t == pytest.approx((50.0 * seg + 50.0 * frac) / 5.0, abs=1e-6)
    assert t[2] < 6 * h  # passed during a piece of the first segment
    # around a corner (the second segment turned by 90 degrees), pieces on their own segments
    corner = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 40.0]])
    cps = _flight(corner, arc)
    t = flown_passage_times(cps, corner, np.array([0] * 6 + [1] * 4), np.array([0, 1]),
                            np.array([0.5, 0.25]), h)
    assert t == pytest.approx([6.0, 14.0], abs=1e-6)


def test_flights_that_pass_together_are_rescheduled_where_the_model_sees_them_apart() -> None:
    """Two crossing drones that the least-jerk model schedules far apart at the crossing,
    but whose flights pass it at the same instant: the deconfliction leaves them alone on
    the model's times and, given the flights (``flown``), staggers them by
    (r_i + r_j) / cruise_speed plus one piece; with no repair round it keeps the grid."""
    a = np.array([[0.0, 100.0], [380.0, 100.0], [400.0, 100.0]])  # the crossing 1/4 along
    b = np.array([[100.0, 0.0], [100.0, 180.0], [100.0, 200.0]])  # and 1/2 along
    paths = [a, b]
    grid = _grid(paths, 60, 120.0)
    x = np.array([100.0, 100.0])
    need = (R[0] + R[1]) / CRUISE + grid.piece_duration
    assert abs(_passage(paths, grid, 0, x) - _passage(paths, grid, 1, x)) > 2 * need
    new, moved = deconflict_waypoints(paths, grid, R, CRUISE, VMAX, sweeps=3)
    assert moved == 0 and np.array_equal(new.segment, grid.segment)
    # the flights: a covers its first 100 m in 60 s, b flies at constant speed
    t = grid.breaks
    flown = np.stack([_flight(a, np.where(t <= 60.0, t * 100.0 / 60.0,
                                          100.0 + (t - 60.0) * 300.0 / 60.0)),
                      _flight(b, t * 200.0 / 120.0)])

    def passage(g: TimeGrid, d: int) -> float:
        """The flight's time at the crossing, moved as the model's moves from ``grid``."""
        p = paths[d]
        seg, frac = (np.array([0]), np.array([100.0 / 380.0])) if d == 0 else (
            np.array([0]), np.array([100.0 / 180.0]))
        return float(flown_passage_times(flown[d], p, grid.segment[d], seg, frac,
                                         grid.piece_duration)[0]
                     + _passage(paths, g, d, x) - _passage(paths, grid, d, x))

    assert abs(passage(grid, 0) - passage(grid, 1)) < 0.1  # the flights meet there
    kept, moved = deconflict_waypoints(paths, grid, R, CRUISE, VMAX, flown=flown)
    assert moved == 0 and np.array_equal(kept.segment, grid.segment)  # no pass without rounds
    new, moved = deconflict_waypoints(paths, grid, R, CRUISE, VMAX, sweeps=3, flown=flown)
    assert moved >= 1
    assert abs(passage(new, 0) - passage(new, 1)) >= need - 1e-6


def test_far_apart_drones_are_left_alone() -> None:
    a = np.array([[0.0, 0.0], [300.0, 0.0], [320.0, 0.0]])
    b = np.array([[0.0, 100.0], [300.0, 100.0], [320.0, 100.0]])
    grid = _grid([a, b], 40, 80.0)
    new, moved = deconflict_waypoints([a, b], grid, R, CRUISE, VMAX)
    assert moved == 0 and np.array_equal(new.segment, grid.segment)


def test_smooth_progress_of_one_leg_is_the_min_jerk_quintic() -> None:
    """A single straight leg flown rest to rest: the least-jerk progress is the quintic
    s = L (10 u^3 - 15 u^4 + 6 u^5), u = t / T, not constant speed."""
    length, pieces, h = 300.0, 40, 2.0
    counts = np.array([pieces])
    frac = np.linspace(0.05, 0.95, 19)
    t = _smooth_passage_times(counts, np.array([length]), np.zeros(19, dtype=int), frac, h)
    duration = pieces * h
    u = np.linspace(0, 1, 20001)
    quintic = 10 * u**3 - 15 * u**4 + 6 * u**5
    expected = np.interp(frac, quintic, u * duration)
    assert t == pytest.approx(expected, abs=0.5)
    # constant speed would be badly early near the start and late near the end
    lin = _passage_times(counts, np.zeros(19, dtype=int), frac, h)
    assert t[0] - lin[0] > 10.0 and lin[-1] - t[-1] > 10.0


def test_smooth_progress_passes_waypoints_at_their_breakpoints() -> None:
    lengths = np.array([100.0, 20.0, 200.0])
    counts = np.array([12, 6, 22])
    h = 1.5
    t = _smooth_passage_times(counts, lengths, np.array([0, 1, 1]), np.array([1.0, 0.0, 1.0]), h)
    assert t == pytest.approx([12 * h, 12 * h, 18 * h], abs=1e-6)


@pytest.mark.parametrize("second", [0.0, 0.05, 2.0])
def test_smooth_progress_is_the_least_squares_optimum_with_its_acceleration_weight(
        second: float) -> None:
    """The banded solve's progress is the minimiser of the squared third differences plus
    ``second`` times the squared second differences, at rest at both ends and through the
    waypoints: the same as a dense least-squares solve of the equality-constrained program
    (its KKT system), built here from the difference matrices themselves."""
    from swarmsync.timing import _least_jerk_progress

    lengths, counts, sub = np.array([100.0, 20.0, 200.0]), np.array([5, 3, 7]), 4
    x = _least_jerk_progress(counts, lengths, sub, second)
    n = sub * int(counts.sum())
    d3 = np.diff(np.eye(n + 1), n=3, axis=0)
    d2 = np.diff(np.eye(n + 1), n=2, axis=0)
    hessian = d3.T @ d3 + second * d2.T @ d2
    waypoints = sub * np.cumsum(counts)[:-1]
    pinned = [0, 1, 2, *waypoints.tolist(), n - 2, n - 1, n]
    values = [0.0, 0.0, 0.0, *np.cumsum(lengths)[:-1].tolist(), *[lengths.sum()] * 3]
    rows = np.eye(n + 1)[pinned]
    kkt = np.block([[hessian, rows.T], [rows, np.zeros((len(pinned), len(pinned)))]])
    expected = np.linalg.solve(kkt, np.concatenate([np.zeros(n + 1), values]))[: n + 1]
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-7 * lengths.sum())


def test_an_acceleration_weight_moves_the_smooth_passages_towards_constant_speed() -> None:
    """With the trajectory programs' weight on squared acceleration the modelled drone
    speeds up sooner and brakes later: every passage inside the legs moves towards the
    constant-speed time, the more so the larger the weight, and the waypoints stay at
    their breakpoints."""
    lengths, counts, h = np.array([100.0, 50.0, 100.0]), np.array([10, 10, 10]), 2.0
    seg, frac = np.repeat([0, 1, 2], 2), np.tile([0.25, 0.75], 3)
    constant = _passage_times(counts, seg, frac, h)
    gap = [np.abs(_smooth_passage_times(counts, lengths, seg, frac, h,
                                        acceleration_weight=w) - constant)
           for w in (0.0, 0.1, 1.0)]
    assert (gap[1] < gap[0]).all() and (gap[2] < gap[1]).all()
    at = _smooth_passage_times(counts, lengths, np.array([1, 2]), np.zeros(2), h,
                               acceleration_weight=1.0)
    assert at == pytest.approx([10 * h, 20 * h], abs=1e-6)


@pytest.mark.parametrize(("drones", "goals", "zones", "seed"),
                         [(16, 3, 30, 67), (12, 4, 30, 111), (6, 5, 23, 67)])
def test_dense_scenarios_with_braided_lanes_plan(drones: int, goals: int, zones: int,
                                                 seed: int) -> None:
    """Generated dense fields where several drones thread the same narrow lane between zones,
    crossing each other's string-pulled paths inside it within a second or two (campaign
    failures before passages were deconflicted): a verified plan, separation included."""
    import swarmsync as ss
    from swarmsync.generate import generate_scenario

    sc = generate_scenario("dense", drones=drones, goals=goals, zones=zones, seed=seed)
    plan = ss.plan(sc)
    report = ss.verify_plan(sc, plan)
    assert report.ok and report.min_separation_ratio >= 1.0


def test_threads_give_the_serial_schedule(monkeypatch: pytest.MonkeyPatch) -> None:
    """Eight drones whose straight paths all cross the centre at mid-flight, at spread
    bearings: reschedules that wait only for the drones they come close to, on two threads,
    give the grid of one-after-the-other, and every pair passes the centre apart; so do the
    repair rounds, here and in a queue through a narrow lane.  (Fleets this small are
    rescheduled on one thread whatever ``threads`` says: the threshold is lowered so that
    the threaded path runs.)"""
    monkeypatch.setattr(timing, "_THREADED_DRONES", 1)
    centre = np.array([300.0, 300.0])
    paths = []
    for k in range(8):
        u = np.array([np.cos(k * np.pi / 8), np.sin(k * np.pi / 8)])
        start, end = centre - (250.0 + 5 * k) * u, centre + 250.0 * u
        paths.append(np.array([start, centre - 40 * u, centre + 40 * u, end, end + 10 * u]))
    radii = np.full(8, 3.0)
    grid = _grid(paths, 80, 160.0)
    serial, moved = deconflict_waypoints(paths, grid, radii, CRUISE, VMAX, threads=1)
    threaded, moved2 = deconflict_waypoints(paths, grid, radii, CRUISE, VMAX, threads=2)
    assert moved >= 4 and moved2 == moved
    assert np.array_equal(serial.segment, threaded.segment)
    # the repair rounds too: each drone waits for its earlier-ranked neighbours only
    queue = lane_queue()
    narrow = [np.array([50.0, 4.0, 50.0]) for _ in queue]
    q_grid = timing.build_time_grid([np.linalg.norm(np.diff(p, axis=0), axis=1)
                                     for p in queue], 10.0, 15.0, 4.0)
    for case, g, w, r in ((paths, grid, None, radii), (queue, q_grid, narrow, np.full(5, 3.0))):
        one, _ = deconflict_waypoints(case, g, r, CRUISE, VMAX, threads=1, sweeps=3, widths=w)
        two, _ = deconflict_waypoints(case, g, r, CRUISE, VMAX, threads=2, sweeps=3, widths=w)
        assert np.array_equal(one.segment, two.segment)
    times = [_passage(paths, serial, d, centre) for d in range(8)]
    gaps = np.diff(np.sort(times))
    assert gaps.min() >= 6.0 / CRUISE + serial.piece_duration - 1e-6


def _schedule_cost(c: np.ndarray, counts: np.ndarray, floor: np.ndarray, h: float, seg: np.ndarray,
                   frac: np.ndarray, sg: np.ndarray, active: np.ndarray, row_cost: np.ndarray,
                   who: np.ndarray, slot: np.ndarray) -> float:
    """The rescheduling program's objective at counts ``c``, each other drone in its cheaper
    order, written out row by row."""
    first = np.concatenate([[0], np.cumsum(c)[:-1]])
    cost = float(np.abs(c - counts).sum())
    for j in np.unique(who):
        order_cost = []
        for z in (0, 1):
            total = 0.0
            for r in np.flatnonzero(who == j):
                if slot[r] in (-1, z):
                    t = h * (first[seg[r]] + frac[r] * c[seg[r]])
                    total += row_cost[r] * max(0.0, active[r] - sg[r] * t)
            order_cost.append(total)
        cost += min(order_cost)
    return cost


def _rescheduled(monkeypatch: pytest.MonkeyPatch, *args: Any,
                 **kwargs: Any) -> tuple[np.ndarray | None, tuple]:
    """``timing._reschedule(*args, **kwargs)`` and the arguments it gave the branch and
    bound (the program)."""
    seen: dict[str, tuple] = {}
    solve = timing._least_cost_counts

    def spy(*program: np.ndarray) -> np.ndarray:
        seen["program"] = program
        return solve(*program)

    monkeypatch.setattr(timing, "_least_cost_counts", spy)
    new = timing._reschedule(*args, **kwargs)
    assert "program" in seen
    return new, seen["program"]


def _every_spread(spare: int, parts: int) -> list[np.ndarray]:
    """Every way to spread ``spare`` pieces over ``parts`` segments (stars and bars)."""
    out = []
    for bars in itertools.combinations(range(spare + parts - 1), parts - 1):
        edges = np.array((-1, *bars, spare + parts - 1))
        out.append(np.diff(edges) - 1)
    return out


@pytest.mark.parametrize("seed", range(12))
def test_rescheduling_finds_the_least_cost_piece_counts(
        seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """On random rescheduling problems (a few segments, drones passing near this one's
    passages at random times), the branch and bound over orders returns piece counts whose
    cost is the least over every possible spread of the pieces, weighed one by one."""
    rng = np.random.default_rng(seed)
    n_s, h = int(rng.integers(2, 6)), 1.0
    counts = rng.integers(2, 8, size=n_s)
    least = np.maximum(1, counts - rng.integers(0, 4, size=n_s))
    n = 120
    seg = rng.integers(0, n_s, size=n)
    frac = rng.random(n)
    other = rng.integers(0, 5, size=n)
    own = timing._passage_times(counts, seg, frac, h)
    t_other = own + rng.normal(0.0, 3.0, size=n)
    need = np.full(n, 2.5)
    new, captured = _rescheduled(monkeypatch, counts, least, seg, frac, np.zeros(n), other,
                                 t_other, need, h)
    program, fixed = captured[:10], captured[10]
    assert fixed is None
    floor = program[1]
    found = _schedule_cost(counts if new is None else new, *program)
    spreads = _every_spread(int(counts.sum() - floor.sum()), n_s)
    assert found == pytest.approx(min(_schedule_cost(floor + d, *program) for d in spreads),
                                  abs=1e-6)
    if new is not None:
        assert new.sum() == counts.sum() and (new >= floor).all()
        assert found < _schedule_cost(counts, *program)  # a change only when it pays


@pytest.mark.parametrize("seed", range(8))
def test_order_tables_hold_each_reachable_schedules_shortfall(seed: int) -> None:
    """Every cell of the shortfall tables that a schedule can reach (at most ``spare``
    pieces before and in a segment together, none before the first, all that are left in
    the last) is the weighted shortfall of its rows written out one by one, for one to five
    segments, with rows cut into chunks or not."""
    rng = np.random.default_rng(300 + seed)
    n_s, h, spare = 1 + seed % 5, 0.7, int(rng.integers(1, 9))
    floor = rng.integers(1, 6, size=n_s)
    n = 90
    seg, frac = rng.integers(0, n_s, size=n), rng.random(n)
    sg = rng.choice([-1.0, 1.0], size=n)
    active = rng.normal(10.0, 8.0, size=n)
    row_cost = rng.random(n) + 0.1
    who, slot = rng.integers(0, 4, size=n), rng.integers(-1, 2, size=n)
    base = np.concatenate([[0], np.cumsum(floor)[:-1]])
    for chunk in (timing._CHUNK, 7 * (spare + 1) ** 2):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(timing, "_CHUNK", chunk)
            tables = timing._order_tables(h, floor, spare, seg, frac, sg, active, row_cost,
                                          who, slot)
        for k in range(n_s):
            for b in range(spare + 1):
                for c in range(spare + 1 - b):
                    if (k == 0 and b) or (k == n_s - 1 and b + c != spare):
                        continue  # not a schedule
                    for j in range(int(who.max()) + 1):
                        for z in (0, 1):
                            rows = np.flatnonzero((seg == k) & (who == j) & np.isin(slot, (-1, z)))
                            t = h * (base[k] + b + frac[rows] * (floor[k] + c))
                            want = float(np.sum(row_cost[rows] * np.maximum(
                                0.0, active[rows] - sg[rows] * t)))
                            assert tables[k, j, z, b, c] == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_rescheduling_keeps_the_count_of_a_lane_segment(
        seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """With one segment fixed (a narrow lane), the branch and bound returns the least-cost
    counts among the spreads that leave that segment at its floor."""
    rng = np.random.default_rng(100 + seed)
    n_s, h = int(rng.integers(3, 6)), 1.0
    counts = rng.integers(2, 8, size=n_s)
    fixed = np.zeros(n_s, dtype=bool)
    fixed[int(rng.integers(0, n_s))] = True
    least = np.maximum(1, counts - rng.integers(0, 4, size=n_s))
    least[fixed] = counts[fixed]
    n = 120
    seg, frac, other = rng.integers(0, n_s, size=n), rng.random(n), rng.integers(0, 5, size=n)
    t_other = timing._passage_times(counts, seg, frac, h) + rng.normal(0.0, 3.0, size=n)
    new, captured = _rescheduled(monkeypatch, counts, least, seg, frac, np.zeros(n), other,
                                 t_other, np.full(n, 2.5), h, fixed=fixed)
    program = captured[:10]
    assert captured[10] is fixed
    floor = program[1]
    found = counts if new is None else new
    assert np.array_equal(found[fixed], counts[fixed])
    spreads = [d for d in _every_spread(int(counts.sum() - floor.sum()), n_s)
               if not d[fixed].any()]
    best = min(_schedule_cost(floor + d, *program) for d in spreads)
    assert _schedule_cost(found, *program) == pytest.approx(best, abs=1e-6)


def test_drones_in_a_narrow_lane_cross_it_in_one_time_and_keep_their_order() -> None:
    """Five drones queue through a lane too narrow to pass side by side (4 m): given the
    corridor widths, each flies it in the same pieces (the fewest any of them may), so the
    order in which they enter is the order in which they leave, and with the repair sweeps
    every pair passes apart.  The lane's entries are shared out together: no two drones
    enter it in the same piece, whether the entries are kept through the reschedules or
    only start them.  In a wide lane their counts stay their own."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0)
    h = grid.piece_duration
    narrow = [np.array([50.0, 4.0, 50.0]) for _ in paths]
    new, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3, widths=narrow)
    fewest = int(np.ceil(500.0 / (0.8 * 15.0 * h) - 1e-9)) + 1
    lane = [int(np.sum(new.segment[d] == 1)) for d in range(5)]
    assert lane == [fewest] * 5
    kept, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3, widths=narrow,
                                   keep_entries=True)
    for schedule in (new, kept):
        entries = sorted(int(np.sum(schedule.segment[d] == 0)) for d in range(5))
        assert np.all(np.diff(entries) >= 1)  # shared out together: one drone per piece
    assert [int(np.sum(kept.segment[d] == 1)) for d in range(5)] == [fewest] * 5
    enter, leave = [], []
    for d, p in enumerate(paths):
        counts = np.bincount(new.segment[d], minlength=len(p) - 1)
        t = _smooth_passage_times(counts, lengths[d], np.array([1, 1]), np.array([0.0, 1.0]), h)
        enter.append(t[0])
        leave.append(t[1])
        assert np.all(np.diff(new.segment[d]) >= 0) and len(new.segment[d]) == grid.n_pieces
    assert np.array_equal(np.argsort(enter), np.argsort(leave))
    assert _closest_in_lane(paths, new, radii, 10.0) > 0
    wide = [np.array([50.0, 50.0, 50.0]) for _ in paths]
    free, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3, widths=wide)
    assert len({int(np.sum(free.segment[d] == 1)) for d in range(5)}) > 1


def test_a_crowded_lane_can_end_the_deconfliction_before_the_reschedules() -> None:
    """On 45 pieces of 2 s, four of the five queueing drones cannot all enter the 4 m lane in
    pieces of their own.  The lane is reported crowded either way; asked to stop there, the
    call returns the grid it was given (nothing rescheduled), and otherwise the
    reschedules run."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 90.0)
    narrow = [np.array([50.0, 4.0, 50.0]) for _ in paths]
    crowded: list[list[int]] = []
    full, moved = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3,
                                       widths=narrow, crowded=crowded)
    assert moved > 0 and not np.array_equal(full.segment, grid.segment)
    stopped: list[list[int]] = []
    same, none = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3, widths=narrow,
                                      crowded=stopped, stop_when_crowded=True)
    assert stopped == crowded and len(crowded[0]) == 4
    assert none == 0 and same is grid
    free, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=3,
                                   widths=[np.full(3, 50.0) for _ in paths],
                                   stop_when_crowded=True)
    assert not np.array_equal(free.segment, grid.segment)  # no lane: the reschedules ran


def test_the_lane_check_alone_reports_what_the_deconfliction_does() -> None:
    """``crowded_lanes`` is the deconfliction's first check without the rest: the same four
    drones of the 4 m lane on 45 pieces of 2 s, none on a longer flight (its segments need
    fewer pieces, which leaves more to enter by), and none where the lane is wide."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    narrow = [np.array([50.0, 4.0, 50.0]) for _ in paths]
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 90.0)
    reported: list[list[int]] = []
    deconflict_waypoints(paths, grid, radii, 10.0, 15.0, widths=narrow, crowded=reported,
                         stop_when_crowded=True)
    assert timing.crowded_lanes(paths, grid, radii, 15.0, narrow) == reported
    assert len(reported[0]) == 4
    longer = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 180.0)
    assert timing.crowded_lanes(paths, longer, radii, 15.0, narrow) == []
    assert timing.crowded_lanes(paths, grid, radii, 15.0, [np.full(3, 50.0)] * 5) == []


def test_a_lane_is_shared_end_to_end_in_one_direction() -> None:
    """Only drones whose paths share a narrow segment end to end and in the same direction
    are given one count on it; a drone alone in a narrow segment, or flying it the other
    way, keeps its own."""
    lane = [[200.0, 0.0], [700.0, 0.0]]
    paths = [np.array([[0.0, -50.0], *lane, [900.0, -40.0]]),
             np.array([[0.0, 60.0], *lane, [950.0, 50.0]]),
             np.array([[900.0, 30.0], *lane[::-1], [0.0, 20.0]]),
             np.array([[0.0, 300.0], [500.0, 300.0], [900.0, 320.0]])]
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    counts = [allocate_pieces(s, 80, last=2) for s in lengths]
    counts = [np.bincount(c, minlength=len(s)) for c, s in zip(counts, lengths, strict=True)]
    least = [np.ceil(s / (0.8 * 15.0 * 2.0)).astype(int) + 1 for s in lengths]
    fixed = [np.zeros(len(c), dtype=bool) for c in counts]
    widths = [np.full(len(s), 4.0) for s in lengths]
    totals = [int(c.sum()) for c in counts]
    timing._fix_lanes(timing._lane_groups(paths, lengths, widths, 12.0), lengths, counts, least,
                      fixed)
    assert fixed[0].tolist() == [False, True, False] == fixed[1].tolist()
    assert not fixed[2].any() and not fixed[3].any()
    assert counts[0][1] == counts[1][1] == max(least[0][1], least[1][1])
    assert [int(c.sum()) for c in counts] == totals
    assert all((c >= lo).all() for c, lo in zip(counts, least, strict=True))


def _parting_queue() -> list[np.ndarray]:
    """The five queueing drones, the last two leaving the lane 60 m further on and 1 m
    aside: (200, 0) -> (760, 1) instead of (700, 0)."""
    paths = lane_queue()
    for d in (3, 4):
        paths[d] = paths[d].copy()
        paths[d][2] = [760.0, 1.0]
    return paths


def test_segments_that_part_at_their_ends_are_one_lane_when_asked() -> None:
    """Narrow segments from one waypoint that stay within a separation of each other along
    the shorter one are one lane with ``parting`` (or with a set of drones that has one of
    its drones); without it, only segments shared end to end are.  A segment from the same
    waypoint that heads 60 m aside, or one flown the other way, is in neither."""
    paths = _parting_queue()
    paths.append(np.array([[0.0, 0.0], [200.0, 0.0], [700.0, 60.0], [900.0, 60.0]]))
    paths.append(np.array([[900.0, 5.0], [760.0, 1.0], [200.0, 0.0], [0.0, 5.0]]))
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    widths = [np.full(len(s), 4.0) for s in lengths]
    assert timing._lane_groups(paths, lengths, widths, 12.0) == [
        [(0, 1), (1, 1), (2, 1)], [(3, 1), (4, 1)]]
    assert timing._lane_groups(paths, lengths, widths, 12.0, parting=True) == [
        [(0, 1), (1, 1), (2, 1), (3, 1), (4, 1)]]
    # for a set of drones, only the lanes that have one of them
    assert timing._lane_groups(paths, lengths, widths, 12.0, parting={4}) == [
        [(0, 1), (1, 1), (2, 1), (3, 1), (4, 1)]]
    assert timing._lane_groups(paths, lengths, widths, 12.0, parting={5, 6}) == [
        [(0, 1), (1, 1), (2, 1)], [(3, 1), (4, 1)]]
    # which is what the planner checks before it reuses a deconfliction's prioritised pass
    radii = np.full(len(paths), 3.0)
    assert timing.parting_joins(paths, radii, widths, True)
    assert timing.parting_joins(paths, radii, widths, {4})
    assert not timing.parting_joins(paths, radii, widths, {5, 6})
    assert not timing.parting_joins(paths, radii, widths, False)


def test_a_parting_lane_is_flown_at_one_pace() -> None:
    """On 50 pieces of 2 s the five drones fly the parting lane at one pace: the 500 m and
    the 560 m segments drift less than half a piece apart over the shorter, every count is
    at least its least count, and every drone keeps its number of pieces."""
    paths = _parting_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 100.0)
    _, counts, least, fixed, _ = timing._schedules(paths, grid, 15.0)
    totals = [int(c.sum()) for c in counts]
    floor = [lo.copy() for lo in least]
    groups = timing._lane_groups(paths, lengths, [np.full(3, 4.0)] * 5, 12.0, parting=True)
    lanes = timing._fix_lanes(groups, lengths, counts, least, fixed)
    assert lanes == groups
    pace = [counts[d][1] / lengths[d][1] for d in range(5)]
    assert len({counts[d][1] for d in range(3)}) == 1
    assert 500.0 * (max(pace) - min(pace)) < 0.5
    assert all(bool(fixed[d][1]) for d in range(5))
    assert [int(c.sum()) for c in counts] == totals
    assert all((c >= lo).all() for c, lo in zip(counts, floor, strict=True))


def test_a_crowded_parting_lane_is_split_by_end_point() -> None:
    """On 45 pieces the five drones cannot all enter the parting lane in pieces of their
    own; its two end points' lanes can (one of the first three drones cannot take the
    lane's count and keeps its own), so the lane is split and nothing is crowded.  On 50
    pieces it stays one lane."""
    paths = _parting_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    widths = [np.array([50.0, 4.0, 50.0]) for _ in paths]
    radii = np.full(5, 3.0)
    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 90.0)
    _, counts, least, fixed, entry = timing._schedules(paths, grid, 15.0)
    whole = timing._fix_lanes(timing._lane_groups(paths, lengths, widths, 12.0, parting=True),
                              lengths, counts, least, fixed)
    assert timing._schedule_lanes(whole, lengths, counts, least, fixed, entry) != []
    _, counts, least, fixed, entry = timing._schedules(paths, grid, 15.0)
    lanes, crowded = timing._share_lanes(paths, lengths, widths, counts, least, fixed, entry,
                                         12.0, parting=True)
    assert lanes == [[(1, 1), (2, 1)], [(3, 1), (4, 1)]] and crowded == []
    assert timing.crowded_lanes(paths, grid, radii, 15.0, widths, parting=True) == []
    longer = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 100.0)
    _, counts, least, fixed, entry = timing._schedules(paths, longer, 15.0)
    lanes, _ = timing._share_lanes(paths, lengths, widths, counts, least, fixed, entry, 12.0,
                                   parting=True)
    assert lanes == [[(d, 1) for d in range(5)]]


@pytest.mark.parametrize("seed", range(8))
def test_lane_entries_are_the_nearest_spaced_slots(seed: int) -> None:
    """A lane's drones get entry pieces inside their windows, ``gap`` apart, and no spaced
    choice in the same order is nearer to where they wanted to enter (brute force); with
    more drones than spaced slots there is none."""
    rng = np.random.default_rng(200 + seed)
    n, gap = int(rng.integers(2, 5)), int(rng.integers(1, 3))
    want = np.sort(rng.integers(0, 12, size=n))
    lo = np.maximum(0, want - rng.integers(0, 5, size=n))
    hi = want + rng.integers(0, 5, size=n)
    lo, hi = np.maximum.accumulate(lo), np.maximum.accumulate(hi)  # windows in want's order
    got = timing._lane_entries(lo, hi, want, gap)
    best = np.inf
    for pick in itertools.product(*(range(a, b + 1) for a, b in zip(lo, hi, strict=True))):
        e = np.array(pick)
        if np.all(np.diff(e) >= gap):
            best = min(best, float(np.abs(e - want).sum()))
    if not np.isfinite(best):
        assert got is None
        return
    assert got is not None
    assert np.all((got >= lo) & (got <= hi))
    assert np.all(np.abs(got[:, None] - got[None, :])[~np.eye(n, dtype=bool)] >= gap)
    assert float(np.abs(got - want).sum()) == best
    assert timing._lane_entries(np.zeros(3, int), np.ones(3, int), np.zeros(3, int), 1) is None


def test_respread_keeps_lane_counts_entries_and_totals() -> None:
    """Re-spreading a drone's pieces around fixed lane entries keeps the lane counts, meets
    every entry, keeps the total and every least count, and spreads the rest by length; an
    entry that the least counts before it cannot meet is refused."""
    lengths = np.array([100.0, 300.0, 500.0, 200.0, 100.0])
    least = np.array([1, 2, 8, 2, 2])
    counts = np.array([4, 8, 8, 6, 4])
    fixed = np.array([False, False, True, False, False])
    entry = np.full(5, -1)
    entry[2] = 6
    out = timing._respread(counts, least, fixed, entry, lengths)
    assert out is not None and out[2] == 8 and out[:2].sum() == 6 and out.sum() == counts.sum()
    assert (out >= least).all() and out[1] > out[0]
    entry[2] = 2  # too few pieces before the lane for its least counts: impossible
    assert timing._respread(counts, least, fixed, entry, lengths) is None


@pytest.mark.parametrize("seed", range(6))
def test_rescheduling_keeps_a_lane_entry(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """With a lane's count and entry fixed, the branch and bound returns the least-cost
    counts among the spreads that keep both."""
    rng = np.random.default_rng(300 + seed)
    n_s, h = int(rng.integers(3, 6)), 1.0
    counts = rng.integers(2, 8, size=n_s)
    k = int(rng.integers(1, n_s))
    fixed = np.zeros(n_s, dtype=bool)
    fixed[k] = True
    least = np.maximum(1, counts - rng.integers(0, 4, size=n_s))
    least[fixed] = counts[fixed]
    entry = np.full(n_s, -1)
    entry[k] = int(counts[:k].sum())
    n = 120
    seg, frac, other = rng.integers(0, n_s, size=n), rng.random(n), rng.integers(0, 5, size=n)
    t_other = timing._passage_times(counts, seg, frac, h) + rng.normal(0.0, 3.0, size=n)
    new, captured = _rescheduled(monkeypatch, counts, least, seg, frac, np.zeros(n), other,
                                 t_other, np.full(n, 2.5), h, fixed=fixed, entry=entry)
    program = captured[:10]
    assert captured[11] is entry
    floor = program[1]
    found = counts if new is None else new
    assert found[k] == counts[k] and found[:k].sum() == entry[k]
    spreads = [d for d in _every_spread(int(counts.sum() - floor.sum()), n_s)
               if not d[k] and (floor + d)[:k].sum() == entry[k]]
    best = min(_schedule_cost(floor + d, *program) for d in spreads)
    assert _schedule_cost(found, *program) == pytest.approx(best, abs=1e-6)


def test_an_overfull_lane_shares_the_fewest_entry_pieces() -> None:
    """Five drones and three entry pieces: no spaced schedule exists, and with a cost on
    sharing, exactly two drones enter in a piece already taken, each inside its window."""
    lo, hi, want = np.zeros(5, int), np.array([1, 1, 2, 2, 2]), np.array([0, 0, 1, 1, 2])
    assert timing._lane_entries(lo, hi, want, 1) is None
    got = timing._lane_entries(lo, hi, want, 1, crowd=100.0)
    assert got is not None and np.all((got >= lo) & (got <= hi))
    assert len(got) - len(set(got.tolist())) == 2


def test_tightest_rows_are_the_last_best_of_each_key() -> None:
    """The tables over keys pick, for every key present among the masked rows, the row with
    the highest score and the last one on ties, keys ascending: what a scan of the rows
    finds (scores on a coarse grid so that ties are common)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(1, 300))
        key = rng.integers(0, 40, n)
        score = np.round(rng.normal(size=n), 1)
        mask = rng.random(n) < 0.6
        expected = []
        for k in sorted(set(key[mask].tolist())):
            rows = [r for r in range(n) if mask[r] and key[r] == k]
            top = max(score[r] for r in rows)
            expected.append(max(r for r in rows if score[r] == top))
        assert timing._tightest(key, score, mask, 40).tolist() == expected


def _random_paths(rng: np.random.Generator, drones: int) -> list[np.ndarray]:
    """Polylines in a 60 m square, some sharing roadmap edges (the same waypoints, in either
    direction) and some crossing, as a fleet's paths do."""
    nodes = rng.uniform(0.0, 60.0, size=(12, 2))
    paths = []
    for _ in range(drones):
        visit = rng.choice(len(nodes), size=int(rng.integers(2, 6)), replace=False)
        paths.append(nodes[visit])
    return paths


def _check_close_runs(paths: list[np.ndarray], radii: np.ndarray) -> None:
    """The runs of :func:`timing._close_runs` hold every pair of points of two drones nearer
    than r_i + r_j + step, and only those, each once (a brute-force check of every pair)."""
    one = bool(np.all(radii == radii[0]))
    step = 0.5 * float(radii.min())
    pts, owner, segs, _, parts = timing._path_samples(paths, step)
    at, seg, lo, hi = timing._close_runs(paths, pts, owner, segs, parts, radii, step)
    assert (lo <= hi).all()
    n_run = hi - lo + 1
    found = np.repeat(at, n_run) * len(pts) + timing._run_rows(lo, n_run)
    assert len(np.unique(found)) == len(found)  # each pair once per direction
    # a run lies on one segment of the drone it names, and the runs come drone by drone
    seg_owner = np.concatenate([np.full(len(p) - 1, i) for i, p in enumerate(paths)])
    assert (owner[lo] == seg_owner[seg]).all() and (owner[hi] == seg_owner[seg]).all()
    assert (np.diff(owner[at]) >= 0).all()
    d2 = np.sum((pts[:, None, :] - pts[None, :, :]) ** 2, axis=2)
    reach = 2.0 * float(radii.max()) + step
    bound = (np.full(d2.shape, np.nextafter(reach, 0.0) ** 2) if one
             else (radii[owner][:, None] + radii[owner][None, :] + step) ** 2)
    close = (d2 <= bound) if one else (d2 < bound)
    close &= owner[:, None] != owner[None, :]
    i, j = np.nonzero(close)
    assert len(i) > 0
    np.testing.assert_array_equal(np.sort(found), np.sort(i * len(pts) + j))


@pytest.mark.parametrize("seed", range(8))
def test_close_runs_are_exactly_the_close_points(seed: int) -> None:
    """The runs of close points found per segment pair are the close pairs of a brute-force
    check, with one radius and with several."""
    rng = np.random.default_rng(seed)
    paths = _random_paths(rng, int(rng.integers(3, 9)))
    radii = (np.full(len(paths), 1.5) if seed % 2 == 0
             else rng.uniform(0.5, 2.5, size=len(paths)))
    _check_close_runs(paths, radii)


@pytest.mark.parametrize("seed", range(4))
def test_the_runs_against_earlier_drones_are_those_of_all_the_runs_in_order(seed: int) -> None:
    """With a priority order, the runs found are exactly the runs against drones placed
    before the point's drone, in the order all the runs have (the order decides ties)."""
    rng = np.random.default_rng(seed)
    paths = _random_paths(rng, int(rng.integers(4, 9)))
    radii = np.full(len(paths), 1.5)
    step = 0.75
    pts, owner, segs, _, parts = timing._path_samples(paths, step)
    every = timing._close_runs(paths, pts, owner, segs, parts, radii, step)
    pos = rng.permutation(len(paths))
    some = timing._close_runs(paths, pts, owner, segs, parts, radii, step, pos)
    seg_owner = np.concatenate([np.full(len(p) - 1, i) for i, p in enumerate(paths)])
    before = pos[seg_owner[every[1]]] < pos[owner[every[0]]]
    assert 0 < before.sum() < len(before)
    for mine, theirs in zip(some, every, strict=True):
        np.testing.assert_array_equal(mine, theirs[before])


def test_a_call_without_repair_rounds_finds_the_runs_against_earlier_drones_only(
        monkeypatch) -> None:
    """Without repair rounds the deconfliction finds only the runs it reads, against
    earlier-ranked drones, and schedules as with all of them; a later call with rounds
    finds them all, once."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    found: list[bool] = []
    real = timing._close_runs

    def counting(*args, **kwargs):
        found.append(len(args) > 7 and args[7] is not None)
        return real(*args, **kwargs)

    grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, 120.0)
    every = timing.CloseRuns()  # all the runs (found for the rounds), read without them
    deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=2, close=every)
    alone, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=0, close=every)
    assert every.earlier is None
    monkeypatch.setattr(timing, "_close_runs", counting)
    close = timing.CloseRuns()
    for sweeps in (0, 0, 2, 0):
        out, _ = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=sweeps,
                                      close=close)
        if sweeps == 0:
            assert np.array_equal(out.segment, alone.segment)
    assert found == [True, False]  # the earlier ones first, all of them for the rounds
    assert close.earlier is not None and close.runs is not None


def test_close_runs_hold_the_point_of_a_segment_of_no_length() -> None:
    """A path with a waypoint twice has a segment of no length, whose one point is close to
    the drones that pass by it (and the points of its neighbours to the others' points)."""
    paths = [np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 0.0], [30.0, 40.0]]),
             np.array([[0.0, 1.0], [60.0, 1.0]]), np.array([[30.0, 60.0], [31.0, 0.5]])]
    _check_close_runs(paths, np.full(3, 1.5))


@pytest.mark.parametrize("seed", range(16))
def test_rescheduling_by_runs_is_rescheduling_by_rows(seed: int) -> None:
    """The program built from runs of close points (their ends, and the runs that cross a
    class of rows one by one) has the same optimum as the program built from every row of
    them: random drones passing this one at random times, runs of random lengths, some far
    enough in time to be dropped or kept only one way, some crossing its passages."""
    rng = np.random.default_rng(300 + seed)
    n_s, h = int(rng.integers(2, 6)), 1.0
    counts = rng.integers(2, 8, size=n_s)
    least = np.maximum(1, counts - rng.integers(0, 4, size=n_s))
    n_samples = 40
    seg = np.sort(rng.integers(0, n_s, size=n_samples))
    frac = rng.random(n_samples)
    offset = rng.normal(0.0, 0.3, size=n_samples)
    own = _passage_times(counts, seg, frac, h) + offset
    # the other drones' samples: increasing times, scattered around this drone's
    n_other, per = 5, 60
    t_all = np.concatenate([np.sort(rng.uniform(-10.0, float(own.max()) + 10.0, size=per))
                            for _ in range(n_other)])
    runs = 50
    other = rng.integers(0, n_other, size=runs)
    local = rng.integers(0, n_samples, size=runs)
    length = rng.integers(1, 12, size=runs)
    first = other * per + rng.integers(0, per - 12, size=runs)
    last = first + length - 1
    need = np.full(runs, 2.0) if seed % 2 else rng.uniform(1.0, 3.0, size=runs)
    size = last - first + 1
    rows_other = timing._run_rows(first, size)
    by_runs = timing._reschedule_runs(counts, least, seg, frac, offset, local, other, first,
                                      last, t_all, need, h)
    by_rows = timing._reschedule_samples(counts, least, seg, frac, offset,
                                         np.repeat(local, size), np.repeat(other, size),
                                         t_all[rows_other], np.repeat(need, size), h)
    if by_rows is None:
        assert by_runs is None
    else:
        assert by_runs is not None
        np.testing.assert_array_equal(by_runs, by_rows)


def test_rescheduling_by_runs_skips_a_drone_that_no_run_comes_near() -> None:
    """A run whose ends lie either side of a passage, but no point of it within ``need`` of
    it (the other drone jumps over it between two points), changes nothing; one point
    within changes the counts, as row by row, though both ends are too far to keep."""
    counts, least = np.array([4, 4]), np.array([1, 1])
    seg, frac, offset = np.array([0]), np.array([0.5]), np.zeros(1)
    own = float(_passage_times(counts, seg, frac, 1.0)[0])  # 2.0 s
    need = np.array([1.0])
    args = (counts, least, seg, frac, offset, np.array([0]), np.array([0]), np.array([0]),
            np.array([2]))
    jump = np.array([own - 5.0, own + 1.5, own + 5.0])  # no point within 1 s of 2 s
    assert timing._reschedule_runs(*args, jump, need, 1.0) is None
    assert timing._reschedule_samples(counts, least, seg, frac, offset, np.zeros(3, int),
                                      np.zeros(3, int), jump, np.full(3, 1.0), 1.0) is None
    near = np.array([own - 30.0, own + 0.5, own + 30.0])  # ends beyond any move, both sides
    by_rows = timing._reschedule_samples(counts, least, seg, frac, offset, np.zeros(3, int),
                                         np.zeros(3, int), near, np.full(3, 1.0), 1.0)
    assert by_rows is not None
    np.testing.assert_array_equal(timing._reschedule_runs(*args, near, need, 1.0), by_rows)


def test_the_close_pairs_are_found_once_for_calls_on_the_same_paths(monkeypatch) -> None:
    """Given a dict kept across calls, the deconfliction finds the close pairs of the paths
    once (they do not depend on the grid), with the same schedules on every grid as calls
    that find their own."""
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    found = []
    real = timing._close_runs

    def counting(*args, **kwargs):
        found.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(timing, "_close_runs", counting)
    close = timing.CloseRuns()
    for t in (90.0, 120.0, 150.0):
        grid = timing.build_time_grid(lengths, 10.0, 15.0, 4.0, t)
        shared, m1 = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=2, close=close)
        own, m2 = deconflict_waypoints(paths, grid, radii, 10.0, 15.0, sweeps=2)
        assert np.array_equal(shared.segment, own.segment) and m1 == m2
    assert len(found) == 1 + 3  # once for the shared calls, once for each of the others
    assert close.samples is not None and close.runs is not None


def test_repair_rounds_that_skip_idle_drones_give_the_same_schedules(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A repair round passes over a drone whose own schedule and neighbours' have not moved
    since its last reschedule changed nothing: the schedules are those of the rounds that
    reschedule every drone, with fewer reschedules (24 drones, the planner's own call)."""
    import swarmsync as ss
    import swarmsync.pipeline as pipeline
    from swarmsync.generate import generate_scenario

    calls: list[tuple[Any, dict[str, Any]]] = []
    real = pipeline.deconflict_waypoints

    def capture(*args: Any, **kwargs: Any) -> Any:
        calls.append((args, {**kwargs, "close": None, "sweeps": 3}))
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "deconflict_waypoints", capture)
    sc = generate_scenario("open", drones=24, goals=6, zones=30, seed=1)
    ss.plan_detailed(sc, ss.PlannerOptions(repair_from_drones=0))
    args, kwargs = calls[0]
    count = [0]
    reschedule = timing._reschedule_runs

    def counted(*a: Any, **k: Any) -> Any:
        count[0] += 1
        return reschedule(*a, **k)

    monkeypatch.setattr(timing, "_reschedule_runs", counted)
    skipping, moved = deconflict_waypoints(*args, **kwargs)
    with_skips, count[0] = count[0], 0
    monkeypatch.setattr(timing, "_SKIP_IDLE", False)
    every, moved_every = deconflict_waypoints(*args, **kwargs)
    assert np.array_equal(skipping.segment, every.segment) and moved == moved_every > 0
    assert with_skips < count[0]
