"""Options are checked when they are made: a wrong value is one ValueError naming the field.

The bad values are those a fuzzing session found accepted (plans returned as verified that
were not, hangs, errors blaming the scenario, tracebacks from deep inside numpy and the
solvers, values quietly replaced) and a representative set of their neighbours.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swarmsync as ss
from factories import open_field
from swarmsync import pipeline as pl
from swarmsync.assignment import AssignmentOptions
from swarmsync.errors import InfeasiblePlanError
from swarmsync.pipeline import PlannerOptions
from swarmsync.relative_corridors import RsfcOptions
from swarmsync.roadmap import RoadmapOptions
from swarmsync.safe_corridors import CorridorOptions
from swarmsync.scenario import MAX_ARRIVAL_TIME
from swarmsync.search import SearchOptions
from swarmsync.solvers import SolverOptions
from swarmsync.timing import MAX_PIECES, TimeGrid, TimingOptions
from swarmsync.tracking import Disturbances, MpcOptions, RotorpyOptions
from swarmsync.verify import VerifyOptions

NAN, INF = math.nan, math.inf

#: (options class, field, a value it must refuse)
BAD: list[tuple[type, str, Any]] = [
    # finding 1: plans returned as verified that break the zones or the speed limit
    (VerifyOptions, "tolerance", NAN), (VerifyOptions, "tolerance", 1e6),
    (RoadmapOptions, "margin", -3.0), (PlannerOptions, "limit_factor", 2.0),
    (PlannerOptions, "limit_factor", 1.5),
    # finding 2: hangs and gigabytes
    (AssignmentOptions, "force_weight", NAN), (AssignmentOptions, "tie_share", NAN),
    (PlannerOptions, "time_stretch", 1e6), (MpcOptions, "settle_time", 1e9),
    (MpcOptions, "rate", 1e6), (MpcOptions, "horizon", 100_000), (MpcOptions, "rate", 100.0),
    # finding 3: errors that blamed the scenario or the planner
    (TimingOptions, "ramp", 0.0), (TimingOptions, "ramp", -1.0), (TimingOptions, "ramp", NAN),
    (PlannerOptions, "time_stretch", 0.5), (PlannerOptions, "time_stretch", 0.0),
    (PlannerOptions, "time_stretch", -1.0), (PlannerOptions, "recovery_rungs", 0),
    (PlannerOptions, "recovery_rungs", -1), (RoadmapOptions, "margin", NAN),
    (SearchOptions, "clearance_weight", NAN), (PlannerOptions, "limit_factor", 0.0),
    (SolverOptions, "max_iter", 0), (SolverOptions, "time_limit", 0.0),
    (SolverOptions, "time_limit", -1.0), (PlannerOptions, "approach_speed", NAN),
    # finding 4: tracebacks from deep inside
    (PlannerOptions, "degree", 0), (PlannerOptions, "degree", 2), (PlannerOptions, "degree", -1),
    (PlannerOptions, "degree", 5.5), (TimingOptions, "max_pieces", 0),
    (TimingOptions, "piece_duration", NAN), (CorridorOptions, "step", 0.0),
    (VerifyOptions, "dt", 0.0), (VerifyOptions, "dt", -1.0),
    (PlannerOptions, "initial_piece_time", NAN), (PlannerOptions, "time_stretch", NAN),
    (SolverOptions, "max_iter", -1), (MpcOptions, "rate", 1e-6),
    (MpcOptions, "osqp_settings", (("rho", -1.0),)),
    (MpcOptions, "osqp_settings", (("bogus", 1),)),
    # finding 5: values quietly replaced or ignored
    (TimingOptions, "piece_duration", 0.0), (TimingOptions, "piece_duration", -2.0),
    (PlannerOptions, "threads", 0), (PlannerOptions, "threads", -1),
    (PlannerOptions, "time_budget", 0.0), (PlannerOptions, "time_budget", NAN),
    (PlannerOptions, "time_budget", -1.0),
    (SearchOptions, "crowd_limit", 0), (SearchOptions, "crowd_limit", 2.5),
    (SearchOptions, "spread_rounds", -1), (SearchOptions, "spread_rounds", 21),
    (TimingOptions, "max_pieces", -5), (TimingOptions, "min_pieces", -3),
    (PlannerOptions, "approach_speed", -1.0), (PlannerOptions, "approach_speed", 0.0),
    (AssignmentOptions, "separation_margin", -100.0),
    (AssignmentOptions, "separation_margin", NAN),
    (AssignmentOptions, "min_approach_angle", -10.0),
    (AssignmentOptions, "min_approach_angle", 400.0), (AssignmentOptions, "force_weight", -1.0),
    (RsfcOptions, "margin", -3.0), (RsfcOptions, "margin", NAN), (RsfcOptions, "directions", 0),
    (CorridorOptions, "max_half_width", -1.0), (RoadmapOptions, "goal_neighbours", -1),
    (RoadmapOptions, "approach_bearings", -3), (RoadmapOptions, "approach_distance", NAN),
    (SolverOptions, "tol_feas", -1.0), (SolverOptions, "tol_feas", NAN),
    (VerifyOptions, "refine", 0), (PlannerOptions, "relinearise", -1),
    (PlannerOptions, "window_pad", -1), (MpcOptions, "max_iter", 1),
    (PlannerOptions, "acceleration_weight", -0.1), (PlannerOptions, "acceleration_weight", NAN),
    (PlannerOptions, "acceleration_weight", 101.0),
    # and their neighbours: infinities, wrong types, the other side of each range
    (PlannerOptions, "degree", 16), (PlannerOptions, "degree", True),
    (PlannerOptions, "degree", 5.0), (PlannerOptions, "limit_factor", INF),
    (PlannerOptions, "time_stretch", 1.0), (PlannerOptions, "time_stretch", INF),
    (PlannerOptions, "initial_piece_time", -1.0), (PlannerOptions, "initial_piece_time", INF),
    (PlannerOptions, "diagnosis_time_limit", 0.0), (PlannerOptions, "group_iterations", 0),
    (PlannerOptions, "group_time_limit", NAN), (PlannerOptions, "loose_split", -1.0),
    (PlannerOptions, "loose_split", NAN), (PlannerOptions, "window_pad", 2.0),
    (PlannerOptions, "threads", 1.5), (PlannerOptions, "recovery_sweeps", -1),
    (PlannerOptions, "initial_cone_rounds", -1), (PlannerOptions, "deconflict", "yes"),
    (PlannerOptions, "synchronise_arrival", 1), (PlannerOptions, "roadmap", {"margin": 1.0}),
    (PlannerOptions, "solver", None),
    (TimingOptions, "ramp", 0.5), (TimingOptions, "piece_duration", INF),
    (TimingOptions, "max_pieces", 10**6), (TimingOptions, "min_pieces", 0),
    (TimingOptions, "min_pieces", 81), (TimingOptions, "repair_sweeps", -1),
    (RoadmapOptions, "margin", INF), (RoadmapOptions, "goal_neighbours", 0),
    (RoadmapOptions, "approach_bearings", 0), (RoadmapOptions, "approach_distance", 0.0),
    (RoadmapOptions, "start_neighbours", 0),
    (SearchOptions, "clearance_weight", -1.0), (SearchOptions, "clearance_reference", 0.0),
    (SearchOptions, "clearance_reference", NAN),
    (AssignmentOptions, "tie_share", -1.0), (AssignmentOptions, "leg_tail", -1.0),
    (CorridorOptions, "step", -1.0), (CorridorOptions, "step", NAN),
    (CorridorOptions, "step", 1e-6), (CorridorOptions, "max_half_width", 0.0),
    (CorridorOptions, "max_half_width", NAN), (CorridorOptions, "max_extension", -1.0),
    (RsfcOptions, "directions", 3), (RsfcOptions, "max_turn", 0.0),
    (RsfcOptions, "max_turn", 200.0), (RsfcOptions, "room", -1.0), (RsfcOptions, "reach", NAN),
    (RsfcOptions, "strategy", "zigzag"),
    (SolverOptions, "max_iter", 2.5), (SolverOptions, "time_limit", NAN),
    (SolverOptions, "tol_feas", 0.0), (SolverOptions, "tol_feas", 1.0),
    (SolverOptions, "tol_gap_abs", 0.0), (SolverOptions, "cone_rounds", -1),
    (VerifyOptions, "tolerance", -1.0), (VerifyOptions, "tolerance", 0.0),
    (VerifyOptions, "tolerance", INF), (VerifyOptions, "dt", NAN), (VerifyOptions, "dt", 1e-6),
    (VerifyOptions, "refine", -1), (VerifyOptions, "min_approach_angle", -1.0),
    (VerifyOptions, "threads", 0),
    (MpcOptions, "settle_time", -1.0), (MpcOptions, "settle_time", NAN),
    (MpcOptions, "rate", 0.0), (MpcOptions, "horizon", 0), (MpcOptions, "max_iter", 0),
    (MpcOptions, "check_termination", 0), (MpcOptions, "eps_abs", 0.0),
    (MpcOptions, "osqp_settings", (("alpha", NAN),)),
    (MpcOptions, "osqp_settings", (("max_iter", 1),)), (MpcOptions, "osqp_settings", "rho"),
    (RotorpyOptions, "physics_rate", 0.0), (RotorpyOptions, "physics_rate", 1e9),
    (RotorpyOptions, "vehicle", "blimp"),
    (Disturbances, "gust_tau", 0.0), (Disturbances, "wind_std", -1.0),
]


@pytest.mark.parametrize(("cls", "name", "value"), BAD,
                         ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in BAD])
def test_a_wrong_value_is_refused_naming_its_field(cls: type, name: str, value: Any) -> None:
    with pytest.raises(ValueError, match=re.escape(f"{cls.__name__}.{name} must be")):
        cls(**{name: value})


#: Values at the ends of the ranges, which are allowed (the checks must not be too tight).
GOOD: list[tuple[type, dict[str, Any]]] = [
    (PlannerOptions, {"degree": 3}), (PlannerOptions, {"degree": 15}),
    (PlannerOptions, {"limit_factor": 1.0}), (PlannerOptions, {"time_stretch": 4.0}),
    (PlannerOptions, {"recovery_rungs": 1, "recovery_sweeps": 0, "initial_piece_time": 0.0}),
    (PlannerOptions, {"window_pad": None, "group_time_limit": INF, "loose_split": INF,
                      "threads": 1, "repair_from_drones": 0, "joint_drones": 0}),
    (PlannerOptions, {"threads": None, "window_pad": 0, "window_cone_rounds": 0}),
    (PlannerOptions, {"time_budget": INF}), (PlannerOptions, {"time_budget": 1e-3}),
    (SearchOptions, {"crowd_limit": 1, "spread_rounds": 0}), (SearchOptions, {"spread_rounds": 20}),
    (TimingOptions, {"ramp": 1.0, "min_pieces": MAX_PIECES, "max_pieces": MAX_PIECES}),
    (TimingOptions, {"piece_duration": 1e-3, "repair_sweeps": 5}),
    (RoadmapOptions, {"margin": 0.0}), (RsfcOptions, {"margin": 0.0, "reach": INF}),
    (RsfcOptions, {"directions": 8, "max_turn": 45.0}),
    (AssignmentOptions, {"tie_share": 0.0, "force_weight": 0.0}),
    (CorridorOptions, {"max_extension": 0.0, "step": 0.04}),
    (SolverOptions, {"time_limit": INF, "cone_rounds": 3}),
    (VerifyOptions, {"tolerance": 1e-2}), (VerifyOptions, {"tolerance": 1e-6}),
    (VerifyOptions, {"dt": 0.25, "refine": 125}), (VerifyOptions, {"threads": 2}),
    (MpcOptions, {"rate": 5.0, "horizon": 5}), (MpcOptions, {"rate": 50.0, "horizon": 50}),
    (MpcOptions, {"rate": 1.0, "settle_time": 0.0, "max_iter": 25, "check_termination": 25}),
    (MpcOptions, {"osqp_settings": (("rho", 0.2), ("alpha", 1.5))}),
]


@pytest.mark.parametrize(("cls", "values"), GOOD, ids=[f"{c.__name__}{v}" for c, v in GOOD])
def test_values_at_the_ends_of_the_ranges_are_allowed(cls: type, values: dict[str, Any]) -> None:
    options = cls(**values)
    assert all(getattr(options, name) == value for name, value in values.items())


def test_the_defaults_are_valid() -> None:
    for cls in (PlannerOptions, TimingOptions, RoadmapOptions, SearchOptions, AssignmentOptions,
                CorridorOptions, RsfcOptions, SolverOptions, VerifyOptions, MpcOptions,
                RotorpyOptions, Disturbances):
        cls()


def test_the_options_of_the_unsafe_plans_are_refused() -> None:
    # each returned a plan "verified" with a loose tolerance: 1.25 m inside a zone, 25 m/s
    # and 22.4 m/s against a 15 m/s limit
    with pytest.raises(ValueError, match=r"RoadmapOptions\.margin"):
        PlannerOptions(roadmap=RoadmapOptions(margin=-3), verify=VerifyOptions(tolerance=NAN))
    with pytest.raises(ValueError, match=r"VerifyOptions\.tolerance"):
        PlannerOptions(limit_factor=2, verify=VerifyOptions(tolerance=NAN))
    with pytest.raises(ValueError, match=r"VerifyOptions\.tolerance"):
        PlannerOptions(limit_factor=1.5, verify=VerifyOptions(tolerance=1e6))
    with pytest.raises(ValueError, match=r"PlannerOptions\.limit_factor"):
        PlannerOptions(limit_factor=1.5)


def test_approaches_the_verifier_would_refuse_are_refused() -> None:
    with pytest.raises(ValueError, match=r"assignment\.min_approach_angle"):
        PlannerOptions(assignment=AssignmentOptions(min_approach_angle=10.0))
    PlannerOptions(assignment=AssignmentOptions(min_approach_angle=15.0))


def test_an_error_names_the_range_and_the_value() -> None:
    with pytest.raises(ValueError) as info:
        TimingOptions(ramp=0.0)
    assert str(info.value) == "TimingOptions.ramp must be a number in [1, 5], got 0.0"


def test_osqp_settings_osqp_refuses_are_named_with_its_reason_and_print_nothing(
        capfd: pytest.CaptureFixture[str]) -> None:
    # OSQP prints its reason ("ERROR in validate_settings: ...") on standard output and
    # raises an exception holding a number: the reason belongs in the error, not the output
    with pytest.raises(ValueError, match="OSQP's setup refused them: rho must be positive"):
        MpcOptions(osqp_settings=(("rho", 0.0),))
    assert capfd.readouterr() == ("", "")


def test_what_other_threads_print_while_osqp_output_is_held_goes_through(
        capsys: pytest.CaptureFixture[str]) -> None:
    import threading

    from swarmsync import tracking

    other = threading.Thread(target=lambda: print("another thread's line"))
    with tracking._osqp_output() as held:
        print("ERROR in validate_settings: rho must be positive")
        other.start()
        other.join()
    assert held == ["ERROR in validate_settings: rho must be positive"]
    assert capsys.readouterr().out == "another thread's line\n"


# -- the recovery ladder stays below MAX_ARRIVAL_TIME -------------------------------------------


def _long_forced_flight() -> ss.Scenario:
    """One drone, 2,900 m in a forced 3,050 s at 1 m/s and 0.01 m/s^2: time enough for a
    trapezoidal profile (3,000 s) but not for a smooth one (it takes about twice as long to
    speed up and slow down), so that the first attempt fails and the ladder stretches T."""
    return open_field([(10.0, 50.0)], [(2910.0, 50.0)], bounds=(0, 0, 2920, 100),
                      limits={"max_speed": 1.0, "max_acceleration": 0.01, "cruise_speed": 0.8},
                      arrival_time=3050.0)


def _spied_arrival_times(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The arrival times of the grids the planner builds for its attempts."""
    times: list[float] = []
    real = pl.build_time_grid

    def spy(*args: Any, **kwargs: Any) -> TimeGrid:
        grid = real(*args, **kwargs)
        times.append(grid.arrival_time)
        return grid

    monkeypatch.setattr(pl, "build_time_grid", spy)
    return times


def test_the_ladder_does_not_attempt_an_arrival_time_beyond_the_cap(
        monkeypatch: pytest.MonkeyPatch) -> None:
    sc = _long_forced_flight()
    times = _spied_arrival_times(monkeypatch)
    # a stretch of 4 would take the second attempt to 12,200 s, beyond three hours
    with pytest.raises(InfeasiblePlanError, match="MAX_ARRIVAL_TIME") as info:
        ss.plan(sc, PlannerOptions(time_stretch=4.0))
    assert "12200" in str(info.value) and "not attempted" in str(info.value)
    assert times and max(times) <= MAX_ARRIVAL_TIME


def test_the_ladder_stretches_below_the_cap(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = _long_forced_flight()
    times = _spied_arrival_times(monkeypatch)
    plan = ss.plan(sc, PlannerOptions(time_stretch=3.0))
    assert plan.arrival_time == pytest.approx(3.0 * 3050.0)
    assert ss.verify_plan(sc, plan).ok and max(times) <= MAX_ARRIVAL_TIME


def test_the_finest_grid_allowed_plans(paper: ss.Scenario) -> None:
    # (at 1,000 pieces the deconfliction's model of the flights failed in LAPACK)
    options = PlannerOptions(timing=TimingOptions(piece_duration=0.01, max_pieces=MAX_PIECES))
    plan = ss.plan(paper, options)
    assert plan.stats["pieces"] == MAX_PIECES and ss.verify_plan(paper, plan).ok


def test_the_finer_grid_of_the_ladder_keeps_max_pieces_within_bounds() -> None:
    timing = TimingOptions(max_pieces=MAX_PIECES)
    grid = TimeGrid(arrival_time=10.0, breaks=np.linspace(0.0, 10.0, 5),
                    segment=np.zeros((1, 4), dtype=np.int64))
    rung, finer, _ = pl._next_rung(2, timing, grid, PlannerOptions(), retime=True)
    assert rung == 3 and finer.max_pieces == MAX_PIECES
    assert finer.piece_duration == timing.piece_duration / 2


# -- the public functions say what they take ----------------------------------------------------


def test_plan_takes_a_scenario_not_a_path(paper: ss.Scenario) -> None:
    with pytest.raises(TypeError, match=r"plan\(\) takes a Scenario .*'x\.yaml'"):
        ss.plan("x.yaml")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"plan_detailed\(\) takes a Scenario"):
        ss.plan_detailed(Path("x.yaml"))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"takes a PlannerOptions"):
        ss.plan(paper, {"degree": 3})  # type: ignore[arg-type]


def test_simulate_and_verify_say_what_they_take(paper: ss.Scenario,
                                                paper_result: ss.PlanResult) -> None:
    plan = paper_result.plan
    with pytest.raises(TypeError, match=r"simulate\(\) takes a Scenario"):
        ss.simulate("paper.yaml", plan)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"simulate\(\) takes a Plan"):
        ss.simulate(paper, "plan.json")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"takes an MpcOptions"):
        ss.simulate(paper, plan, options={"rate": 5})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed"):
        ss.simulate(paper, plan, seed=-1)
    with pytest.raises(TypeError, match=r"verify_plan\(\) takes a Plan"):
        ss.verify_plan(paper, "plan.json")  # type: ignore[arg-type]
