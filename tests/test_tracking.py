"""MPC tracking in closed loop: physical facts, known optima and hand-built arrival cases."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import osqp
import pytest
import scipy.linalg

from swarmsync.bezier import BezierTrajectory
from swarmsync.errors import SwarmsyncError
from swarmsync.plan import DronePlan, Plan
from swarmsync.scenario import Scenario, parse_scenario
from swarmsync.tracking import (
    MpcOptions,
    OptionalDependencyError,
    TrackResult,
    build_mpc,
    early_arrivals,
    final_arrival,
    first_arrival,
    planned_arrival,
    planned_final_arrival,
    simulate,
    solve_mpc,
    triple_integrator,
    write_tracking,
)

# -- named cases -----------------------------------------------------------------------------


def min_jerk_line(a: tuple[float, float], b: tuple[float, float], duration: float,
                  t0: float = 0.0) -> BezierTrajectory:
    """The rest-to-rest minimum-jerk line from a to b: a quintic with control points aaabbb."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return BezierTrajectory(breaks=np.array([t0, t0 + duration]),
                            control_points=np.array([pa, pa, pa, pb, pb, pb])[None])


def constant_velocity_line(a: tuple[float, float], b: tuple[float, float],
                           duration: float) -> BezierTrajectory:
    """Uniform motion from a to b: a degree-5 Bezier with evenly spaced control points."""
    cps = np.linspace(np.asarray(a, dtype=float), np.asarray(b, dtype=float), 6)
    return BezierTrajectory(breaks=np.array([0.0, duration]), control_points=cps[None])


def fleet_case(lines: list[tuple[tuple[float, float], tuple[float, float]]], duration: float,
               *, starts: list[tuple[float, float]] | None = None,
               zones: Sequence[tuple[float, float, float]] = (),
               radius: float = 3.0, limits: dict[str, float] | None = None,
               arrival_points: list[tuple[float, float]] | None = None,
               make: Callable[..., BezierTrajectory] = min_jerk_line) -> tuple[Scenario, Plan]:
    """One drone per (start, end) line, all arriving at ``duration``; optional keep-out zones."""
    starts = starts if starts is not None else [a for a, _ in lines]
    doc: dict[str, object] = {
        "name": "lines",
        "bounds": [-100, -100, 400, 400],
        "zones": [{"center": [x, y], "radius": r} for x, y, r in zones],
        "drones": [{"id": f"D{k + 1}", "start": list(s), "radius": radius}
                   for k, s in enumerate(starts)],
        "goals": [{"id": f"G{k + 1}", "position": list(b)} for k, (_, b) in enumerate(lines)],
    }
    if limits is not None:
        doc["limits"] = limits
    scenario = parse_scenario(doc)
    drones = []
    for k, (a, b) in enumerate(lines):
        arrive = arrival_points[k] if arrival_points is not None else b
        drones.append(DronePlan(id=f"D{k + 1}", goal=f"G{k + 1}", radius=radius,
                                arrival_point=np.asarray(arrive, dtype=float),
                                path=np.array([a, b], dtype=float),
                                trajectory=make(a, b, duration)))
    return scenario, Plan(scenario="lines", arrival_time=duration, drones=tuple(drones))


def two_parallel_lines() -> tuple[Scenario, Plan]:
    """Two drones 10 m apart flying 100 m east in 20 s past a zone 20 m south of the lower one."""
    return fleet_case([((0.0, 0.0), (100.0, 0.0)), ((0.0, 10.0), (100.0, 10.0))], 20.0,
                      zones=[(50.0, -20.0, 5.0)])


def octagon_excess(vec: np.ndarray, limit: float) -> float:
    """Largest excess over the octagon bound (|x|, |y| <= L, |x +- y| <= sqrt(2) L), relative."""
    x, y = vec[..., 0], vec[..., 1]
    rows = [np.abs(x), np.abs(y), np.abs(x + y) / math.sqrt(2), np.abs(x - y) / math.sqrt(2)]
    return float(max(r.max() for r in rows) / limit - 1.0)


# -- the model and the QP --------------------------------------------------------------------


def test_discretisation_is_the_exact_zero_order_hold() -> None:
    dt = 0.05
    a_d, b_d = triple_integrator(dt)
    a_c = np.zeros((6, 6))
    a_c[0:2, 2:4] = np.eye(2)
    a_c[2:4, 4:6] = np.eye(2)
    b_c = np.zeros((6, 2))
    b_c[4:6] = np.eye(2)
    big = np.zeros((8, 8))
    big[:6, :6], big[:6, 6:] = a_c, b_c
    exp = scipy.linalg.expm(big * dt)
    np.testing.assert_allclose(a_d, exp[:6, :6], atol=1e-14)
    np.testing.assert_allclose(b_d, exp[:6, 6:], atol=1e-14)


def test_qp_dimensions() -> None:
    prob = build_mpc(15.0, 4.0, MpcOptions(horizon=10))
    assert prob.n_variables == 6 * 11 + 2 * 10
    assert prob.n_constraints == 6 * 11 + 8 * 10 + 2 * 10
    assert prob.cost.shape == (prob.n_variables, prob.n_variables)


def test_unconstrained_mpc_step_equals_lqr_gain() -> None:
    # With the LQR cost-to-go as terminal cost, the finite-horizon MPC's first move is the
    # infinite-horizon LQR feedback, whatever the horizon (Bellman); bounds inactive here.
    opts = MpcOptions(horizon=8, eps_abs=1e-10, eps_rel=1e-10, polish=True, observer_gain=0.0)
    prob = build_mpc(100.0, 100.0, opts)
    q = np.diag([5.0, 5.0, 0.1, 0.1, 0.0, 0.0])
    r = 0.01 * np.eye(2)
    p_inf = scipy.linalg.solve_discrete_are(prob.a_d, prob.b_d, q, r)
    gain = np.linalg.solve(r + prob.b_d.T @ p_inf @ prob.b_d, prob.b_d.T @ p_inf @ prob.a_d)
    x0 = np.array([0.3, -0.2, 0.1, 0.05, 0.0, 0.02])
    ref = np.zeros((9, 6))
    sol = solve_mpc(prob, x0, ref, np.zeros((8, 2)))
    np.testing.assert_allclose(sol.jerk, -gain @ x0, rtol=1e-5, atol=1e-7)


def test_on_a_feasible_reference_the_mpc_keeps_to_it() -> None:
    traj = min_jerk_line((0.0, 0.0), (60.0, 30.0), 15.0)
    dt = 0.05
    t = 3.0 + dt * np.arange(21)
    ref = np.column_stack([traj.evaluate(t), traj.evaluate(t, 1), traj.evaluate(t, 2)])
    jerk = np.diff(ref[:, 4:6], axis=0) / dt
    sol = solve_mpc(build_mpc(15.0, 4.0), ref[0], ref, jerk)
    np.testing.assert_allclose(sol.states, ref, atol=1e-4)
    np.testing.assert_allclose(sol.jerk, jerk[0], atol=1e-3)
    assert not sol.relaxed


def test_the_qp_is_set_up_once_per_drone(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    original = osqp.OSQP.setup

    def counting_setup(self: osqp.OSQP, *args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", counting_setup)
    scenario, plan = two_parallel_lines()
    result = simulate(scenario, plan, disturbance=False)
    assert len(calls) == len(plan.drones)
    assert result.solve_times.shape == (2, len(result.times))


# -- closed loop on the integrator -----------------------------------------------------------


def test_without_disturbance_a_feasible_plan_is_tracked_to_a_centimetre() -> None:
    scenario, plan = two_parallel_lines()
    result = simulate(scenario, plan, disturbance=False)
    assert isinstance(result, TrackResult)
    for d in result.drones:
        assert d.max_position_error < 1e-2
        assert d.max_velocity_error < 1e-2
        assert d.lag is not None and abs(d.lag) < 0.01
    assert result.n_relaxed == 0 and result.n_failed == 0
    assert result.times[-1] >= plan.arrival_time + result.options.settle_time - 1e-9
    assert result.positions.shape == (2, len(result.times), 2)


def test_bounds_hold_under_a_large_initial_offset() -> None:
    limits = {"cruise_speed": 5.0, "max_speed": 12.0, "max_acceleration": 3.0}
    # The drone starts 20 m from the plan's start and has to catch up at full thrust.
    scenario, plan = fleet_case([((0.0, 0.0), (100.0, 50.0))], 20.0,
                                starts=[(-14.142, 14.142)], limits=limits)
    opts = MpcOptions()
    result = simulate(scenario, plan, options=opts, disturbance=False)
    v, a, u = result.velocities[0], result.accelerations[0], result.inputs[0]
    assert octagon_excess(v, 12.0) <= 1e-3
    assert octagon_excess(a, 3.0) <= 1e-3
    assert np.abs(u).max() <= opts.max_jerk * (1 + 1e-3)
    # It does saturate (else the test would prove nothing), and it does catch up.
    assert octagon_excess(a, 3.0) > -1e-2
    assert result.drones[0].max_position_error == pytest.approx(20.0, abs=0.01)
    err = np.linalg.norm(result.positions[0] - result.ref_positions[0], axis=1)
    assert err[result.times > 10.0].max() < 1e-2
    assert result.n_relaxed == 0 and result.n_failed == 0


def test_arrival_times_match_a_constant_velocity_case() -> None:
    # Uniform motion to the arrival points, 10 m and 14 m out in 20 s (0.5 and 0.7 m/s), so
    # the arrival times are known: (distance - tolerance) / speed = 19 s and 19.2857 s.
    lines = [((0.0, 0.0), (10.0, 0.0)), ((0.0, 10.0), (14.0, 10.0))]
    scenario, plan = fleet_case(lines, 20.0, make=constant_velocity_line)
    result = simulate(scenario, plan, disturbance=False)
    one, two = result.drones
    assert one.planned_arrival == pytest.approx(19.0, abs=1e-6)
    assert two.planned_arrival == pytest.approx(13.5 / 0.7, abs=1e-6)
    # The drone starts at rest behind a moving reference and has caught up well before.
    assert one.tracked_arrival == pytest.approx(19.0, abs=2e-3)
    assert two.tracked_arrival == pytest.approx(13.5 / 0.7, abs=2e-3)
    assert one.lag == pytest.approx(one.tracked_arrival - one.planned_arrival)
    assert result.planned_arrival_spread == pytest.approx(13.5 / 0.7 - 19.0, abs=1e-6)
    assert result.arrival_spread == pytest.approx(13.5 / 0.7 - 19.0, abs=4e-3)


def _there_and_back() -> BezierTrajectory:
    """2 m/s from (0, 0) to (20, 0) in 10 s, then 1 m/s back to (10, 0) in 10 s."""
    out = np.linspace([0.0, 0.0], [20.0, 0.0], 6)
    back = np.linspace([20.0, 0.0], [10.0, 0.0], 6)
    return BezierTrajectory(breaks=np.array([0.0, 10.0, 20.0]),
                            control_points=np.stack([out, back]))


def test_a_drone_that_passes_its_arrival_point_arrives_when_it_comes_back() -> None:
    """A flight that passes its arrival point on the way (at 4.75 s) and comes back to it
    (within 0.5 m from 19.5 s) arrives at 19.5 s; the first entry is still there to ask for.
    (At 256 drones three drones with time to spare did so 43-107 s early, and their first
    entries made a fleet's arrival spread of 105 s.)"""
    traj, point = _there_and_back(), np.array([10.0, 0.0])
    assert planned_arrival(traj, point, 0.5) == pytest.approx(4.75, abs=1e-7)
    assert planned_final_arrival(traj, point, 0.5) == pytest.approx(19.5, abs=1e-7)
    times = np.linspace(0.0, 20.0, 401)
    track = traj.evaluate(times)
    assert first_arrival(times, track, point, 0.5) == pytest.approx(4.75)
    assert final_arrival(times, track, point, 0.5) == pytest.approx(19.5)
    assert final_arrival(times, track, np.array([20.0, 0.0]), 0.5) is None  # it leaves
    assert planned_final_arrival(traj, np.array([20.0, 0.0]), 0.5) is None
    assert final_arrival(times, track * 0.0, np.array([0.0, 0.3]), 0.5) == 0.0  # always in
    scenario, plan = fleet_case([((0.0, 0.0), (10.0, 0.0))], 20.0,
                                make=lambda a, b, duration: _there_and_back())
    d = simulate(scenario, plan, disturbance=False).drones[0]
    assert d.planned_arrival == pytest.approx(19.5, abs=1e-7)
    assert d.tracked_arrival == pytest.approx(19.5, abs=0.1)


def test_early_arrivals_are_the_drones_at_their_point_well_before_the_common_time() -> None:
    """Of two drones arriving at 20 s, the one that passes its point at 4.75 s and comes back
    is early (by 15.25 s); the min-jerk one, within 0.5 m of its point from 18.34 s, is not.
    With ``ahead`` beyond 15.25 s neither is; a circle of 20 m, which the min-jerk one enters
    at 13.47 s, finds both."""
    def make(a: tuple[float, float], b: tuple[float, float], duration: float) -> BezierTrajectory:
        return _there_and_back() if b == (10.0, 0.0) else min_jerk_line(a, b, duration)

    _, plan = fleet_case([((0.0, 0.0), (10.0, 0.0)), ((0.0, 50.0), (100.0, 50.0))], 20.0,
                         make=make)
    assert early_arrivals(plan) == ["D1"]
    assert early_arrivals(plan, ahead=15.2) == ["D1"]
    assert early_arrivals(plan, ahead=15.3) == []
    near = planned_arrival(plan.drones[1].trajectory, np.array([100.0, 50.0]), 20.0)
    assert near == pytest.approx(13.468, abs=1e-3)
    assert early_arrivals(plan, tolerance=20.0) == ["D1", "D2"]
    with pytest.raises(ValueError, match="ahead"):
        early_arrivals(plan, ahead=0.0)


def test_first_arrival_interpolates_between_samples() -> None:
    times = np.array([0.0, 1.0, 2.0, 3.0])
    track = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    assert first_arrival(times, track, np.array([2.0, 0.0]), 0.5) == pytest.approx(1.5)
    assert first_arrival(times, track, np.array([0.0, 0.3]), 0.5) == 0.0
    assert first_arrival(times, track, np.array([2.0, 5.0]), 0.5) is None


def test_planned_arrival_of_a_min_jerk_line() -> None:
    # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 reaches 1 - 0.5 / 100 at the root of a quintic.
    traj = min_jerk_line((0.0, 0.0), (100.0, 0.0), 20.0)
    roots = np.roots([6.0, -15.0, 10.0, 0.0, 0.0, -(1.0 - 0.5 / 100.0)])
    tau = min(r.real for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0)
    assert planned_arrival(traj, np.array([100.0, 0.0]), 0.5) == pytest.approx(20 * tau, abs=1e-7)
    assert planned_arrival(traj, np.array([100.0, 3.0]), 0.5) is None


def test_fleet_separation_and_clearance_are_measured_on_the_flown_tracks() -> None:
    scenario, plan = two_parallel_lines()
    result = simulate(scenario, plan, disturbance=False)
    # 10 m apart with r_i + r_j = 6 m; the lower line passes 20 m from a zone of radius 5.
    assert result.min_separation_ratio == pytest.approx(10.0 / 6.0, abs=1e-4)
    assert result.min_clearance == pytest.approx(20.0 - 5.0 - 3.0, abs=1e-4)


def test_progress_counts_the_steps_and_changes_nothing() -> None:
    """``progress`` is told the steps done, rising to all of them, about a hundred times,
    and the flight is the one simulated without it; anything but a function is refused."""
    scenario, plan = two_parallel_lines()
    calls: list[tuple[int, int]] = []
    told = simulate(scenario, plan, seed=7, progress=lambda done, total: calls.append(
        (done, total)))
    quiet = simulate(scenario, plan, seed=7)
    np.testing.assert_array_equal(told.positions, quiet.positions)
    steps = len(told.times)
    done = [d for d, _ in calls]
    assert {t for _, t in calls} == {steps} and done[-1] == steps
    assert done == sorted(set(done)) and 80 <= len(calls) <= 120
    with pytest.raises(TypeError, match="progress must be a function"):
        simulate(scenario, plan, progress=5)  # type: ignore[arg-type]


def _same_flight(a: TrackResult, b: TrackResult) -> None:
    """Two results of one closed loop: every flown array and count equal, bit for bit."""
    for name in ("positions", "velocities", "accelerations", "inputs", "iterations",
                 "disturbance_estimates"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.n_relaxed, a.n_failed, a.drones) == (b.n_relaxed, b.n_failed, b.drones)


def test_processes_share_the_fleet_out_and_change_nothing() -> None:
    """Two or three processes (one of them with two drones, and more asked than there are
    drones) fly the closed loop of one, bit for bit: the drones do not interact and each
    process draws the whole fleet's disturbances.  Progress rises to every step."""
    scenario, plan = fleet_case([((0.0, 0.0), (60.0, 0.0)), ((0.0, 20.0), (60.0, 30.0)),
                                 ((0.0, 40.0), (50.0, 60.0))], 12.0)
    alone = simulate(scenario, plan, seed=3)
    for workers in (2, 5):
        calls: list[int] = []
        shared = simulate(scenario, plan, seed=3, workers=workers,
                          progress=lambda done, _, seen=calls: seen.append(done))
        _same_flight(alone, shared)
        assert calls == sorted(set(calls)) and calls[-1] == len(alone.times)


def test_a_tracking_process_that_dies_is_an_error_that_says_what_to_do() -> None:
    """A worker killed mid-flight (as for want of memory) makes ``simulate`` raise, naming
    the exit code and the way out, rather than wait for it."""
    import multiprocessing
    import os
    import signal
    import threading
    import time

    scenario, plan = fleet_case([((0.0, 0.0), (300.0, 0.0)), ((0.0, 30.0), (300.0, 30.0))],
                                200.0)
    outcome: list[BaseException] = []

    def track() -> None:
        try:
            simulate(scenario, plan, workers=2)
        except BaseException as e:  # (reported to the test's thread)
            outcome.append(e)

    def workers() -> list[multiprocessing.Process]:
        return [p for p in multiprocessing.active_children()
                if p.name.startswith("swarmsync-tracking-")]

    runner = threading.Thread(target=track)
    runner.start()
    deadline = time.monotonic() + 60.0
    while not workers() and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(workers()[0].pid, signal.SIGKILL)
    runner.join(60.0)
    assert not runner.is_alive() and len(outcome) == 1
    assert isinstance(outcome[0], SwarmsyncError)
    assert "exit code -9" in str(outcome[0]) and "workers=1" in str(outcome[0])


@pytest.mark.parametrize("workers", [0, -2, 1.5, True, "2"])
def test_workers_must_be_a_whole_number_of_processes(workers: object) -> None:
    scenario, plan = two_parallel_lines()
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        simulate(scenario, plan, workers=workers)  # type: ignore[arg-type]


def test_disturbances_are_seeded_and_small() -> None:
    scenario, plan = two_parallel_lines()
    first = simulate(scenario, plan, seed=7)
    again = simulate(scenario, plan, seed=7)
    other = simulate(scenario, plan, seed=8)
    np.testing.assert_array_equal(first.positions, again.positions)
    assert not np.array_equal(first.positions, other.positions)
    for d in first.drones:
        assert 1e-3 < d.max_position_error < 0.2
        assert d.lag is not None and abs(d.lag) < 0.1


def test_the_observer_estimates_a_steady_gust() -> None:
    # A gust with a long correlation time is nearly constant: the observer must find it.
    from swarmsync.tracking import Disturbances

    calm = Disturbances(gust_std=0.3, gust_tau=1e4, jerk_noise_std=0.0, position_noise_std=0.0,
                        velocity_noise_std=0.0, acceleration_noise_std=0.0)
    scenario, plan = two_parallel_lines()
    with_obs = simulate(scenario, plan, options=MpcOptions(disturbances=calm), seed=3)
    without = simulate(scenario, plan, options=MpcOptions(disturbances=calm, observer_gain=0.0),
                       seed=3)
    late = with_obs.times > 5.0
    err_with = np.linalg.norm(with_obs.positions - with_obs.ref_positions, axis=2)[:, late]
    err_without = np.linalg.norm(without.positions - without.ref_positions, axis=2)[:, late]
    assert err_with.max() < 1e-2 < err_without.max()


# -- files -----------------------------------------------------------------------------------


def test_write_tracking_files(tmp_path: Path) -> None:
    scenario, plan = two_parallel_lines()
    result = simulate(scenario, plan, disturbance=False)
    paths = write_tracking(result, tmp_path / "out")
    assert [p.name for p in paths] == ["tracking.json", "tracking.csv"]
    doc = json.loads(paths[0].read_text())
    assert [d["id"] for d in doc["drones"]] == ["D1", "D2"]
    assert set(doc["drones"][0]) >= {"id", "planned_arrival", "tracked_arrival", "lag",
                                     "max_position_error", "rms_position_error",
                                     "max_velocity_error"}
    fleet = doc["fleet"]
    assert fleet["plant"] == "integrator"
    assert fleet["min_separation_ratio"] == pytest.approx(result.min_separation_ratio)
    assert fleet["mpc_solve_time_median"] <= fleet["mpc_solve_time_p99"]
    lines = paths[1].read_text().splitlines()
    assert lines[0] == "t,drone,x,y,vx,vy,x_ref,y_ref,vx_ref,vy_ref"
    assert len(lines) == 1 + 2 * len(result.times)
    assert lines[1].startswith("0.0000,D1,0.000000,0.000000,")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["tracking.csv",
                                                                    "tracking.json"]


def test_single_drone_without_zones_writes_null_figures(tmp_path: Path) -> None:
    scenario, plan = fleet_case([((0.0, 0.0), (30.0, 0.0))], 8.0)
    result = simulate(scenario, plan, disturbance=False)
    assert math.isinf(result.min_separation_ratio) and math.isinf(result.min_clearance)
    doc = json.loads(write_tracking(result, tmp_path)[0].read_text())
    assert doc["fleet"]["min_separation_ratio"] is None
    assert doc["fleet"]["min_clearance"] is None
    assert doc["fleet"]["arrival_spread"] == 0.0


# -- settings --------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [{"horizon": 0}, {"rate": -1.0}, {"input_weight": 0.0},
                                 {"observer_gain": 1.5}, {"terminal_cost": "cubic"},
                                 {"max_iter": 0}])
def test_invalid_options_are_refused(bad: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        MpcOptions(**bad)  # type: ignore[arg-type]


def test_unknown_plant_is_refused() -> None:
    scenario, plan = two_parallel_lines()
    with pytest.raises(ValueError, match="plant"):
        simulate(scenario, plan, plant="helicopter")  # type: ignore[arg-type]


# -- RotorPy ---------------------------------------------------------------------------------


def test_missing_rotorpy_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [m for m in sys.modules if m == "rotorpy" or m.startswith("rotorpy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rotorpy", None)  # makes any rotorpy import fail
    scenario, plan = two_parallel_lines()
    with pytest.raises(OptionalDependencyError, match=r"pip install swarmsync\[rotorpy\]") as e:
        simulate(scenario, plan, plant="rotorpy")
    assert isinstance(e.value, ImportError) and isinstance(e.value, SwarmsyncError)


def test_rotorpy_quadrotor_tracks_a_gentle_trajectory() -> None:
    pytest.importorskip("rotorpy")
    # 22 m in 10 s (peak 4.2 m/s) with aerodynamics, wind and measurement noise on.
    scenario, plan = fleet_case([((0.0, 0.0), (20.0, 10.0))], 10.0)
    result = simulate(scenario, plan, plant="rotorpy", seed=1)
    d = result.drones[0]
    assert d.max_position_error < 1.0
    assert d.tracked_arrival is not None and d.lag is not None and abs(d.lag) < 0.5
    assert result.n_failed == 0


def test_paper_plan_on_the_disturbed_integrator_meets_the_tracking_targets(
    paper, paper_result
) -> None:
    """Issue targets: max position error < 0.3 m, velocity error < 0.1 m/s, |lag| < 0.05 s,
    separation ratio >= 1 and clearance >= 0 on the flown tracks."""
    res = simulate(paper, paper_result.plan)
    for d in res.drones:
        assert d.max_position_error < 0.3
        assert d.max_velocity_error < 0.1
        assert abs(d.lag) < 0.05
    assert res.min_separation_ratio >= 1.0
    assert res.min_clearance >= 0.0
    assert res.planned_arrival_spread < 1e-6  # the common arrival manoeuvre


@pytest.mark.slow
def test_rotorpy_vehicles_flown_in_processes_fly_as_in_one() -> None:
    """On RotorPy each process builds and flies only its own vehicles: the same flights."""
    pytest.importorskip("rotorpy")
    scenario, plan = fleet_case([((0.0, 0.0), (20.0, 10.0)), ((0.0, 30.0), (20.0, 40.0))], 6.0)
    _same_flight(simulate(scenario, plan, plant="rotorpy", seed=2),
                 simulate(scenario, plan, plant="rotorpy", seed=2, workers=2))


@pytest.mark.slow
def test_paper_plan_on_rotorpy_with_aerodynamics(paper, paper_result) -> None:
    """Issue targets on RotorPy (aero on, wind and noise on): max position error < 1.0 m, max
    velocity error < 0.3 m/s, |lag| < 0.2 s, separation and clearance held."""
    pytest.importorskip("rotorpy")
    res = simulate(paper, paper_result.plan, plant="rotorpy")
    print("rotorpy max velocity errors:", [round(d.max_velocity_error, 3) for d in res.drones])
    for d in res.drones:
        assert d.max_position_error < 1.0
        assert d.max_velocity_error < 0.3
        assert d.lag is not None and abs(d.lag) < 0.2
    assert res.min_separation_ratio >= 1.0
    assert res.min_clearance >= 0.0
