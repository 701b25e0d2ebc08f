"""The orchestrator: ``plan(scenario, options) -> Plan`` chains the stages and times each one.

It adds no algorithm of its own beyond the recovery ladder when the joint program is
infeasible: (1) lengthen the common arrival time by ``time_stretch`` (reported in
``stats["arrival_time_extended"]``, never silent) and repair the deconfliction's schedule
(``recovery_sweeps``), (2) also refine the time grid.  When all
fail, an elastic solve names the pair (and pieces) that cannot be separated.  Every plan is
checked by the independent verifier before it is returned; a plan that fails it is never
returned.
"""

from __future__ import annotations

import hashlib
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from swarmsync._checks import argument, check, flag, instance, positive, real, refuse, whole
from swarmsync.assignment import Assignment, AssignmentOptions, assign_goals
from swarmsync.bezier import BezierTrajectory
from swarmsync.decomposition import (
    Decomposition,
    concat_constraints,
    group_constraints,
    solve_decomposed,
    subproblem,
)
from swarmsync.errors import InfeasiblePlanError, ScenarioError, listed
from swarmsync.plan import DronePlan, Plan, finite_or_none
from swarmsync.relative_corridors import (
    RelativeConstraints,
    RsfcOptions,
    build_relative_constraints,
    candidate_pieces,
    corridor_boxes,
    lane_reversals,
)
from swarmsync.roadmap import Roadmap, RoadmapOptions, build_roadmap
from swarmsync.safe_corridors import CorridorOptions, Corridors, build_corridors
from swarmsync.scenario import MAX_ARRIVAL_TIME, Limits, Scenario
from swarmsync.search import (
    PathTable,
    SearchOptions,
    extract_path,
    search_paths,
    shorten_path,
    spread_paths,
)
from swarmsync.solvers import (
    MAX_CONE_ROUNDS,
    MAX_ITERATIONS,
    MIN_ITERATIONS,
    ClarabelSolve,
    SolverOptions,
    Solves,
    run_solves,
    solve_linear_part,
    worker_threads,
)
from swarmsync.timing import (
    MAX_PIECES,
    MAX_REPAIR_SWEEPS,
    CloseRuns,
    TimeGrid,
    TimingOptions,
    build_time_grid,
    crowded_lanes,
    deconflict_waypoints,
    parting_joins,
)
from swarmsync.trajopt import (
    TrajectoryProblem,
    TrajectoryQP,
    build_trajectory_qp,
    coarse_problem,
    jerk_cost,
    jerk_reference,
    pinned_control_points,
    refined_control_points,
    solve_trajectory_qp,
    trajectory_qp_solves,
)
from swarmsync.verify import VerifyOptions, VerifyReport, verify_plan

__all__ = ["STAGES", "PlanResult", "PlannerOptions", "plan", "plan_detailed"]

#: Largest :attr:`PlannerOptions.acceleration_weight` [s^2] (the command line's range too).
MAX_ACCELERATION_WEIGHT = 100.0


@dataclass(frozen=True)
class PlannerOptions:
    """All planner settings; each stage's options are documented with the stage.

    Every value is checked when the options are made (a :class:`ValueError` names the field
    and its range): each stage's options by their own class, and here their classes, the
    ranges below, and that ``assignment.min_approach_angle`` is at least
    ``verify.min_approach_angle`` (else the verifier refuses what the assignment allows).

    Attributes
    ----------
    degree:
        Bezier degree of every piece, from 3 (the braking piece is a cubic, and plan files
        need it) to 15 (5: the least for C2 min-jerk, and the best conditioned; 7 gives more
        room at corridor switches at about four times the solve time).
    acceleration_weight:
        Weight ``w`` [s^2] of the squared acceleration in every trajectory program's cost,
        ``int |j|^2 + w |a|^2 dt``, from 0 (the paper's minimum jerk) to 100; 0.02 by
        default.  The deconfliction's model of the flights minimises the same cost.  On
        minimum jerk some drones scheduled to wait on their approach leg brake into the
        arrival area, go about 50 m back (to where the common arrival manoeuvre starts) and
        come in again.  With the weight, and the model on the same cost, more attempts
        plan (the weight in the programs alone planned 13 of the 256-drone fleets below).
        ``fleet_sample.py`` (BENCHMARKS.md, 2026-12-17), 0.02 against 0:
        ``open`` 256 drones seeds 0-13, 14 / 14 both, 8 on the first attempt instead of 4,
        about half the planning time in all, 16 such drones instead of 41; 64 drones seeds
        0-39, 37 first attempts instead of 36, 3 such drones instead of 9; 128 drones seeds
        0-11, 10 first attempts instead of 11, 7 such drones instead of 10.  At 0.03 the
        paper's per-drone flights break a relative corridor (a group program of two).
    relinearise:
        Extra joint solves with normals rebuilt from the last solution (cost never rises),
        from 0 to 10.
    limit_factor:
        Fraction of the speed and acceleration limits the optimiser may use (numerical room),
        in (0, 1].
    deconflict:
        Reschedule drones whose paths pass close to each other (shared nodes, crossings,
        shared lanes) so that they pass at different times, before any trajectory program
        (:func:`swarmsync.timing.deconflict_waypoints`).
    synchronise_arrival:
        Give every drone the same last piece (a braking manoeuvre along its last leg) so that
        all cross any arrival tolerance at the same instant, not only rest at the same time.
    approach_speed:
        Speed [m/s] at which drones enter that last piece (reduced where legs are short), > 0.
    time_stretch:
        Factor applied to the arrival time at each later rung of the recovery ladder; after
        a crowded lane, at most this factor and at least half of it: the least such time at
        which no narrow lane is crowded (found by the lane check alone, in milliseconds).
        In (1, 4].  A rung that would need an arrival time above
        :data:`~swarmsync.scenario.MAX_ARRIVAL_TIME` is not attempted: the ladder ends there.
    recovery_rungs:
        Attempts at most, along the ladder: as planned; the same arrival time with the
        deconfliction's repair rounds, or without them when the first attempt had them
        (``repair_from_drones``; only after drones that could not be separated); a
        longer arrival time with them (after a crowded lane, first without them: its
        entries are kept instead); then a twice finer grid as well
        (:func:`_next_rung`).  A step that is skipped is not an attempt; the ladder ends
        after the finer grid.  From 1 to 10.  A ladder that ends without a plan is run once
        more on paths spread off crowded roadmap edges, if any edge carries more than
        ``search.crowd_limit`` drones (:func:`~swarmsync.search.spread_paths`).
    limit_rungs:
        Attempts beyond ``recovery_rungs`` where the ladder's last one failed on drones
        that cannot follow their corridors within the limits (tight turns between zones):
        each lengthens the arrival time of the attempt before by ``time_stretch``, on the
        grid of the rung before the finer one (on which such drones needed longer), until
        one plans or fails otherwise.  Speeds fall with the arrival time and
        accelerations with its square, so a drone that can follow its corridors at all
        does so at some arrival time; with the default 6 and ``time_stretch`` 1.25, the
        last is 4.8 times the first.  From 0 to 20.
    separation_rungs:
        Attempts beyond ``recovery_rungs`` where the ladder's last one failed on drones
        that cannot be separated, in a fleet of at most ``joint_drones`` (whose failed
        attempts are proofs, and take seconds): each lengthens the arrival time of the
        attempt before by ``time_stretch``, on the grid of the ladder's last rung (the
        finer one, unless ``recovery_rungs`` ends the ladder before it), until one plans
        or fails otherwise.  Drones that take turns through a narrow gap
        need time to wait for each other: a fleet of 9 between 15 zones, refused after
        1.25 times its first arrival time, plans at 1.56 times it.  From 0 to 20.
    recovery_sweeps:
        Repair rounds of the deconfliction on the second and third attempts, and on the
        first from ``repair_from_drones``
        (:attr:`~swarmsync.timing.TimingOptions.repair_sweeps`): drones that share a lane
        with a dozen others can be left no slot by the prioritised pass alone.  From 0 to
        :data:`~swarmsync.timing.MAX_REPAIR_SWEEPS`.
    repair_from_drones:
        Fleets of this many drones or more (an integer >= 0) run the repair rounds from the
        first attempt, and the second attempt (after drones that could not be separated)
        keeps the arrival time without them (its deconfliction is the first one's
        prioritised pass, not run again).  A failed attempt costs more than the rounds
        there.  Samples (``benchmarks/fleet_sample.py``, one thread per seed, this default
        against the rule switched off; the same arrival time on every seed either way):

        - 64 drones, seeds 0-39: 36 first attempts instead of 31; plan time median
          1.79 s against 1.80 s, 90th percentile 2.8 s instead of 6.3 s;
        - 96 drones, seeds 0-11: 9 first attempts either way; median 3.5 s instead of
          4.9 s, but 74 s in all against 62 s (one seed: 24 s instead of 5 s, as its first
          attempt fails);
        - 128 drones, seeds 0-11: 9 first attempts instead of 8; median 7.4 s instead of
          9.0 s, 121 s in all instead of 132 s.

        A plan that would pass without the rounds pays for them: 64 drones seed 0
        deconflicts in 0.44 s instead of 0.15 s.  Below 64 drones they cost more than
        they save (32 and 48 drones: the same outcomes or one more first attempt in 30
        seeds, 9-12 % more time).
    retime_flights:
        After the first attempt whose drones cannot all be separated, run it again (the
        same grid, arrival time and options; not counted in ``recovery_rungs``) with the
        deconfliction's repair rounds rescheduling from the passage times the attempt's
        per-drone flights actually have
        (``deconflict_waypoints(flown=...)``), instead of its least-jerk model's (unless
        there are no rounds to run: ``recovery_sweeps=0`` and none asked for).  The
        flights pass waypoints away from the breakpoints between their segments (the
        corridors overlap there): at 64 drones the model is off by 1.7 s at the median,
        and by 4-10 s at the pairs that could not be separated, which it had scheduled
        apart.  Samples in BENCHMARKS.md.
    initial_cone_rounds:
        The per-drone programs without relative constraints (stage 6) impose their speed
        and acceleration limits lazily (:attr:`~swarmsync.solvers.SolverOptions.cone_rounds`):
        solved first with the cones of the fast pieces only, then with those a solution
        breaks; the optimum is the same.  At 64 drones the stage takes a fifth less time
        (0.54 -> 0.42 s).  The joint program imposes every cone: there one drone breaking a
        cone makes the whole program solve again (at 64 drones the joint program takes 67
        iterations instead of 33); window programs start from the cones their reference
        nearly reaches (``window_cone_rounds``).  From 0 to
        :data:`~swarmsync.solvers.MAX_CONE_ROUNDS`.
    initial_piece_time:
        Longest duration [s] of a piece of a per-drone program (stage 6): each drone's runs
        of pieces in one segment are merged into pieces of as many of the grid's as fit in
        this time (:func:`~swarmsync.trajopt.coarse_problem`; at least one), and its flight
        is then cut back into the grid's pieces, exactly.  A drone's own program has no use
        for the breakpoints of the others (the shared grid is the union of the fleet's):
        merged, it is a fraction of the size (64 drones: 4 pieces of 2.0 s in one, the
        stage in 0.31 s instead of 0.50 s; the paper's in 17 ms instead of 30 ms).  Its
        optimum is a flight of the grid's program, though not its optimum there: 0.24 % more
        jerk over the 64-drone fleet, 2.5 % for the drone that lost most.  Longer pieces
        lose more (4 pieces of 4.6 s at 256 drones: 1.4 % over the fleet, 11 % for one
        drone, whose flight moved 96 m from the grid's optimum), and the plans that follow
        from the references are then another draw (256 drones seed 2, which planned, did
        not).  A drone whose merged program fails is solved on the grid.  0 solves every
        drone on the grid; finite, >= 0.
    diagnosis_time_limit:
        Time [s] the elastic solve that names the pair to blame may take, in (0, 3600].
    lazy_rounds:
        Solves in which far relative constraints may be added back before all are imposed,
        from 0 to 100.
    decompose:
        Solve the trajectory program in independent groups of drones
        (:mod:`swarmsync.decomposition`), falling back to the joint program when a group's
        program is infeasible; ``False`` always solves the joint program.
    lane_capacity_check:
        An attempt on which the drones of a narrow lane (a corridor too narrow to pass side
        by side, shared end to end) have fewer entry pieces than drones
        (:func:`swarmsync.timing.deconflict_waypoints`) goes on to the next attempt without
        solving (two drones would enter the lane together); the last attempt always solves.
        Whether or not it is on, every attempt after a crowded lane keeps the lanes' shared
        entries (:attr:`~swarmsync.timing.TimingOptions.keep_lane_entries`).
    group_iterations:
        Interior-point iterations a group's program may take before the joint program is
        tried instead (feasible group programs take 20-40); as
        :attr:`~swarmsync.solvers.SolverOptions.max_iter`, from 10 to 10,000.
    group_time_limit:
        Time [s] a group's or window's program may take (Clarabel's ``time_limit``); by
        default none, so that the plan does not depend on the machine's speed or load: the
        iterations bound these programs.  (At 256 drones the largest window program, 72,048
        variables, takes 31 iterations of about a second; under the solver's 30 s limit it
        ended "almost solved" after 30 on a quiet machine, and on a loaded one earlier and
        worse.)  The per-drone and joint programs keep ``solver.time_limit``.  > 0, or
        ``math.inf``.
    loose_split, loose_drones:
        Inside a group or window program of at least ``loose_drones`` drones, the relative
        constraints its reference meets by ``loose_split`` [m] or more are split into a
        fixed half-plane per drone (at the midpoint, as against drones outside), so that
        fewer joint rows couple the program (:mod:`swarmsync.decomposition`, fact 5): at 256
        drones the largest window (76 drones) takes 5.4 s instead of 39.7 s.  Split from
        2 m that window is infeasible; a program that fails with its loose pairs split is
        solved again with them joint.  ``math.inf`` never splits.  No program up to 128
        drones (at most 41 drones) is affected.  ``loose_split`` is >= 0 (or ``math.inf``),
        ``loose_drones`` an integer >= 0.
    window_pad:
        Groups are first re-planned only in time windows around the constraints their
        reference trajectories break, this many pieces either side (the rest of each flight
        keeps its reference), an integer >= 0; ``None`` re-plans groups over the whole
        flight at once.
    window_holds:
        A window re-plans each of its drones only within ``window_pad`` pieces of the
        window's constraints that its reference has closer than twice their separation, and
        holds its other pieces at the reference; a window that fails so is solved again
        with every piece free.  (A window spans every piece its drones' breaches join in
        time, and most of a drone's pieces in it were far from any other drone.)  At 256
        drones the largest program has 36,036 variables instead of 49,500.
    window_cone_rounds:
        Window programs impose first the speed and acceleration limits that their reference
        comes within 30 % of, and the others lazily, in up to this many solves before one
        with every cone (:attr:`~swarmsync.solvers.SolverOptions.cone_rounds`; the optimum
        is the same).  A window's reference is a flight that its program only moves near its
        breaches: the limits it binds are those the reference nearly reaches.  At 256 drones
        the largest window has 2,605 of its 20,925 cones at first, and its solution meets
        the others by a quarter of their limit or more (one solve, 1.5 s instead of 2.5 s).
        Programs over whole flights, which come after failed windows and fail more often
        (a failure would take a solve a round), impose every cone; so does 0.  At most
        :data:`~swarmsync.solvers.MAX_CONE_ROUNDS`.
    joint_drones:
        The most drones (an integer >= 0) whose joint program is tried when a group's
        program fails without a proof that the joint one is infeasible too; a larger fleet
        goes on to its next attempt instead.  At 256 drones one interior-point iteration of
        the joint program takes about 14 s, so it ended at its time limit (30 s) every time,
        after minutes of lazy rounds and retries (seed 1: two attempts ended so, 461 s of
        solves in all); at 128 drones it takes 0.5 s.  Above 48 drones it has planned
        nothing the next attempt did not: with 160 instead, the samples of 56 (seeds 0-19),
        64 (0-39; ``dense`` 0-9), 96 and 128 drones (0-11) have the same outcomes seed by
        seed, in more time (64 drones seed 20: 52 s instead of 35 s; 96 drones 86 s in all
        instead of 73 s, 128 drones 141 s instead of 116 s).  A larger fleet also skips
        the whole-flight group programs after failed windows, except on its last attempt:
        on the samples of 2026-12-17 (fourth session) they planned nothing there either,
        and took up to 70 s a failed attempt.
    solver:
        Clarabel settings of every program; the planner's default turns iterative
        refinement off (half the time per iteration) and retries a program that stalls or
        runs out of iterations with it on, then with every limit cone, then with
        equilibration toggled (:func:`_retries`).
    threads:
        Threads that solve independent programs (per drone, per group, and the
        deconfliction's reschedules) at once, an integer >= 1; ``None``:
        one per CPU (at most 8).  The plan does not depend on it.  The per-drone programs
        are built on the calling thread, which hands their solves to the others (and
        solves too when they fall behind); fleets of fewer than 384 drones' reschedules
        use one thread: more only slow them down.
    time_budget:
        Wall-clock seconds [s] the planner may spend looking for a plan, > 0 (``inf``: no
        limit).  It is checked before the assignment, once the drones' paths are made,
        between the stages of an attempt, between chunks of the deconfliction's search for
        close pairs and between its reschedules of single drones, between the per-drone
        programs, between the decomposed solve's calls to the solver, and before each
        attempt; the assignment's HiGHS, the group and window programs' Clarabel and the
        proofs of infeasibility stop at it (at 1,024 drones the assignment's relaxation
        alone runs for minutes).  A plan found within the budget is the plan found without
        it, but one that would have come later is not found (an
        :class:`~swarmsync.errors.InfeasiblePlanError` with ``constraint="time_budget"``
        names the attempts made).  A call can run past it by as much as one step between
        those checks: a stage without solver calls, such as building the relative
        corridors or the verification (about a second at 256 drones; at 512 drones a
        budget of 42 s, spent in the deconfliction, stopped the plan at 42.4 s, and at
        51.9 s when the budget was checked between repair rounds only).  A plan found is
        verified whatever the budget.
    """

    roadmap: RoadmapOptions = field(default_factory=RoadmapOptions)
    search: SearchOptions = field(default_factory=SearchOptions)
    assignment: AssignmentOptions = field(default_factory=AssignmentOptions)
    corridors: CorridorOptions = field(default_factory=CorridorOptions)
    timing: TimingOptions = field(default_factory=TimingOptions)
    rsfc: RsfcOptions = field(default_factory=RsfcOptions)
    solver: SolverOptions = field(default_factory=lambda: SolverOptions(refine=False))
    verify: VerifyOptions = field(default_factory=VerifyOptions)
    degree: int = 5
    acceleration_weight: float = 0.02
    relinearise: int = 0
    limit_factor: float = 0.995
    synchronise_arrival: bool = True
    deconflict: bool = True
    approach_speed: float = 3.0
    time_stretch: float = 1.25
    recovery_rungs: int = 4
    limit_rungs: int = 6
    separation_rungs: int = 6
    recovery_sweeps: int = 3
    repair_from_drones: int = 64
    retime_flights: bool = True
    initial_cone_rounds: int = 3
    initial_piece_time: float = 8.0
    diagnosis_time_limit: float = 10.0
    lazy_rounds: int = 3
    decompose: bool = True
    lane_capacity_check: bool = True
    group_iterations: int = 60
    group_time_limit: float = math.inf
    loose_split: float = 5.0
    loose_drones: int = 48
    window_pad: int | None = 4
    window_holds: bool = True
    window_cone_rounds: int = 2
    joint_drones: int = 48
    threads: int | None = None
    time_budget: float = math.inf

    def __post_init__(self) -> None:
        check(self, roadmap=instance(RoadmapOptions), search=instance(SearchOptions),
              assignment=instance(AssignmentOptions), corridors=instance(CorridorOptions),
              timing=instance(TimingOptions), rsfc=instance(RsfcOptions),
              solver=instance(SolverOptions), verify=instance(VerifyOptions),
              degree=whole(3, 15), acceleration_weight=real(0.0, MAX_ACCELERATION_WEIGHT),
              relinearise=whole(0, 10),
              limit_factor=positive(1.0, why="the share of the limits the optimiser may use"),
              synchronise_arrival=flag(), deconflict=flag(), approach_speed=positive(),
              time_stretch=real(1.0, 4.0, above=True), recovery_rungs=whole(1, 10),
              limit_rungs=whole(0, 20), separation_rungs=whole(0, 20),
              recovery_sweeps=whole(0, MAX_REPAIR_SWEEPS), repair_from_drones=whole(0),
              retime_flights=flag(), initial_cone_rounds=whole(0, MAX_CONE_ROUNDS),
              initial_piece_time=real(0.0, MAX_ARRIVAL_TIME),
              diagnosis_time_limit=positive(3600.0), lazy_rounds=whole(0, 100),
              decompose=flag(), lane_capacity_check=flag(),
              group_iterations=whole(MIN_ITERATIONS, MAX_ITERATIONS),
              group_time_limit=positive(infinite=True), loose_split=real(0.0, infinite=True),
              loose_drones=whole(0), window_pad=whole(0, optional=True), window_holds=flag(),
              window_cone_rounds=whole(0, MAX_CONE_ROUNDS), joint_drones=whole(0),
              threads=whole(1, optional=True, why="None: one per CPU"),
              time_budget=positive(infinite=True))
        if self.assignment.min_approach_angle < self.verify.min_approach_angle:
            raise refuse("PlannerOptions.assignment.min_approach_angle",
                         f"at least verify.min_approach_angle, {self.verify.min_approach_angle:g}",
                         self.assignment.min_approach_angle,
                         "the verifier would refuse the approaches the assignment allows")


@dataclass(frozen=True)
class PlanResult:
    """A plan with the intermediate results of every stage (for figures and debugging)."""

    plan: Plan
    roadmap: Roadmap
    assignment: Assignment
    paths: list[np.ndarray]
    corridors: list[Corridors]
    grid: TimeGrid
    initial: np.ndarray
    relative: RelativeConstraints
    problem: TrajectoryProblem
    decomposition: Decomposition | None
    report: VerifyReport

    def joint_program(self) -> TrajectoryQP:
        """The joint program of the whole fleet with the final relative constraints.

        With decomposition on, this program is never solved by the planner; its optimum is
        what the decomposed solve restricts (for baselines and inspection).
        """
        return build_trajectory_qp(self.problem, self.relative)


class _LadderEnded(Exception):
    """The recovery ladder ended without a plan, and its diagnosis is the caller's to make
    (:meth:`_Planner.fly` with ``last=False``)."""


@dataclass(frozen=True)
class _Failure:
    """What a failed rung of the ladder leaves for the diagnosis.

    ``relative`` is ``None`` when drones failed alone (``lonely``); else the constraints of
    the program that failed, restricted to ``group`` (fleet indices) when a decomposed group
    was proven infeasible on its own.
    """

    problem: TrajectoryProblem
    relative: RelativeConstraints | None
    grid: TimeGrid
    lonely: list[int]
    group: list[int] | None = None
    stalled: bool = False
    reference: np.ndarray | None = None  # (N, K, m, 2) the attempt's reference flights


#: The stages timed in ``stats["stage_seconds"]`` (every key is always present).
STAGES = ("roadmap", "search", "assignment", "corridors", "timing", "initial", "rsfc",
          "qp_build", "qp_solve", "verify")


_log = logging.getLogger(__name__)


class _Clock:
    """Stage times; each lap is also logged (``logging`` level DEBUG, logger
    ``swarmsync.pipeline``, with the record's ``stage`` and ``seconds``), so that a long or
    failing run shows where its time went.  Each attempt of the recovery ladder (with the
    record's ``attempt``), and why one did not plan, are logged at level INFO."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._t = self.start = time.perf_counter()
        self._lock = threading.Lock()  # (laps come from worker threads too)

    def elapsed(self) -> float:
        """Seconds since the clock started."""
        return time.perf_counter() - self.start

    def lap(self, name: str) -> None:
        with self._lock:
            now = time.perf_counter()
            spent, self._t = now - self._t, now
            self.seconds[name] = self.seconds.get(name, 0.0) + spent
        _log.debug("stage %s: %.3f s (%.3f s in all)", name, spent, self.seconds[name],
                   extra={"stage": name, "seconds": spent})


def _arrival_points(sc: Scenario, rm: Roadmap, asg: Assignment) -> np.ndarray:
    """(N, 2) arrival points: the goal for a lone drone, else on the ring along its approach."""
    out = np.empty((len(sc.drones), 2))
    for g, goal in enumerate(sc.goals):
        members = asg.drones_at(g)
        gp = np.asarray(goal.position)
        for d in members:
            if len(members) == 1:
                out[d] = gp
            else:
                node = rm.nodes[rm.approach[g][asg.slot[d]]]
                u = (node - gp) / np.linalg.norm(node - gp)
                out[d] = gp + goal.arrival_radius * u
    return out


def _paths(sc: Scenario, rm: Roadmap, table: Any, asg: Assignment,
           arrivals: np.ndarray, nodes_of: list[np.ndarray] | None = None) -> list[np.ndarray]:
    """Each drone's path (points, string-pulled) to its arrival point: through the roadmap
    nodes ``nodes_of[d]``, or by default its shortest path to its approach."""
    paths = []
    for d in range(len(sc.drones)):
        g, a = int(asg.goal[d]), int(asg.slot[d])
        nodes = extract_path(rm, table, d, g, a) if nodes_of is None else nodes_of[d]
        pts = rm.nodes[nodes].copy()
        pts[-1] = arrivals[d]
        shared = len(asg.drones_at(g)) > 1
        pts = shorten_path(rm, pts, keep_last=1 if shared else 0)
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6
        pts = pts[keep]
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        paths.append(pts)
    return paths


def _arrival_manoeuvre(
    paths: list[np.ndarray], arrivals: np.ndarray, grid: TimeGrid, opt: PlannerOptions,
    max_acceleration: float, max_speed: float, corridors: list[Corridors] | None = None,
) -> tuple[np.ndarray | None, dict[str, Any] | None]:
    """The common last piece: every drone flies the same braking profile along its last leg.

    Each drone's last piece is ``p(tau) = arrival - u D (1 - tau)^3``: it enters at speed
    ``3 D / h`` and comes to rest with zero acceleration.  Since the profile is the same for
    all, every drone crosses any arrival tolerance (``D (1 - tau)^3 = tol``) at the same
    instant: the planned arrival spread is zero by construction.  ``D`` is the largest
    distance that fits 0.9 of every last leg, ``opt.approach_speed`` and the limits, and
    keeps the control points that continuity gives the piece before (1.6 D and 2.5 D behind
    the arrival at degree 5) inside the corridor of the last leg (given ``corridors``; else on
    0.9 of the leg); without room for at least 1 m (``None``), only the arrival state is
    pinned.
    """
    if not opt.synchronise_arrival:
        return None, None
    from swarmsync.bezier import elevation_matrix

    cubic = elevation_matrix(3, opt.degree) @ np.array([1.0, 0.0, 0.0, 0.0])  # (1 - tau)^3
    # C1 and C2 continuity put the piece before it at distances ``dist * (2 - b1)`` and
    # ``dist * (4 - 4 b1 + b2)`` from the arrival (control points b of the profile): those
    # must lie in the last leg's corridor too (with pieces of hundreds of seconds, 0.9 of
    # the leg put them behind its first waypoint, outside the corridor before the turn)
    reach = 4.0 - 4.0 * cubic[1] + cubic[2]
    h = grid.piece_duration
    legs = np.array([np.linalg.norm(p[-1] - p[-2]) for p in paths])
    u = np.stack([(p[-1] - p[-2]) / max(float(n), 1e-12)
                  for p, n in zip(paths, legs, strict=True)])
    room = legs if corridors is None else np.array([
        _room_behind(c, a, v) for c, a, v in zip(corridors, arrivals, u, strict=True)])
    dist = min(opt.approach_speed * h / 3.0, 0.9 * float(legs.min()),
               0.9 * float(room.min()) / reach,
               0.5 * opt.limit_factor * max_acceleration * h * h / 6.0,
               0.5 * max_speed * h / 3.0)
    if dist < 1.0:
        return None, None
    final = arrivals[:, None, :] - dist * cubic[None, :, None] * u[:, None, :]
    return final, {"distance": dist, "duration": h, "entry_speed": 3.0 * dist / h}


def _room_behind(corridor: Corridors, arrival: np.ndarray, u: np.ndarray) -> float:
    """How far [m] the corridor of the last leg reaches behind ``arrival`` along ``-u``
    (the leg's direction, unit): the least ``s`` at which ``arrival - s u`` leaves it."""
    a, b = corridor.A[-1], corridor.b[-1]
    closing = a @ u < -1e-12  # the rows that the point meets going back along the leg
    if not closing.any():
        return math.inf
    slack = np.maximum(b[closing] - a[closing] @ arrival, 0.0)
    return float(np.min(slack / -(a[closing] @ u)))


def _check_arrivals(sc: Scenario, arrivals: np.ndarray) -> None:
    r = sc.drone_radii
    n = len(arrivals)
    for i in range(n):
        d = np.linalg.norm(arrivals[i + 1 :] - arrivals[i], axis=1) - r[i] - r[i + 1 :]
        for k in np.flatnonzero(d < 0):
            j = i + 1 + int(k)
            raise InfeasiblePlanError(
                f"drones {sc.drones[i].id} and {sc.drones[j].id} would arrive "
                f"{d[k] + r[i] + r[j]:.2f} m apart, closer than their radii allow; move their "
                "goals apart",
                stage="assignment",
                constraint="separation",
                drones=[sc.drones[i].id, sc.drones[j].id],
            )


class _Programs:
    """Counts the programs solved during one plan, their iterations and the largest size,
    and the group and window programs not solved again (``reused``: their solution was
    that of the same program solved before)."""

    def __init__(self) -> None:
        self.programs = 0
        self.iterations = 0
        self.largest = (0, 0)
        self.reused = 0

    def add(self, qp: TrajectoryQP, iterations: int) -> None:
        self.programs += 1
        self.iterations += iterations
        self.largest = max(self.largest, (qp.problem.n_variables, qp.problem.n_constraints))


def _program_key(qp: TrajectoryQP) -> bytes:
    """A digest of everything a program's solution depends on: its conic problem, the cones
    it imposes first, and the map from its variables back to control points.

    Group and window programs recur within a plan, bit for bit.  A window that fails grows
    and the attempt is made again: every other unit of its waves is built again as it was.
    After a failed whole-flight group the others are solved again too.  At 256 drones
    (seed 1) 40 s of the plan's 72 s were group and window solves, and half of them were
    of programs solved before (one of 66,240 variables, 8.8 s).  The solver is
    deterministic, so their solution is the one already found.
    """
    p = qp.problem
    digest = hashlib.blake2b(digest_size=20)
    for part in (p.P.indptr, p.P.indices, p.P.data, p.q, p.A.indptr, p.A.indices, p.A.data,
                 p.b, np.array([p.n_zero, p.n_nonneg, p.n_soc3, *qp.shape]),
                 np.array([p.cost_unit, qp.scale]), qp.centre,
                 np.zeros(0) if qp.likely_cones is None else qp.likely_cones,
                 np.zeros(0) if qp.free is None else qp.free,
                 np.zeros(0) if qp.held is None else qp.held):
        data = np.ascontiguousarray(part).tobytes()
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.digest()


#: Largest equality residual (scaled units, a few millimetres) of a solution that the
#: projection onto the equalities may correct; an "almost solved" point further off is no
#: solution: projecting it would bend the trajectory where the residual was.
_EQUALITY_SLACK = 1e-5


def _and_retries(solver: SolverOptions) -> Iterator[SolverOptions]:
    """``solver``, then its :func:`_retries`, made only when the caller asks for them: few
    programs need one, and the three copies of the settings took 60 us a program."""
    yield solver
    yield from _retries(solver)


def _retries(solver: SolverOptions) -> list[SolverOptions]:
    """Settings to try, in turn, after a numerical stall with ``solver``'s: iterative
    refinement on; then every limit cone from the start; then equilibration toggled.

    On grids of short pieces the programs are badly conditioned: at 160 pieces, 64 drones
    (seed 15), two of 64 per-drone programs end "almost solved" off their equalities with
    the lazy cones, and both the lazy and the full program with refinement; one is solved
    by refinement alone, the other by the full program.  Equilibration (the single retry
    before) stalls on both.
    """
    out = [replace(solver, refine=True)] if not solver.refine else []
    if solver.cone_rounds > 0:
        out.append(replace(solver, refine=True, cone_rounds=0))
    out.append(replace(solver, equilibrate=not solver.equilibrate, refine=True, cone_rounds=0))
    return out


def _stalled(raw_status: str, solver: SolverOptions) -> bool:
    """Whether a solve ended in a numerical stall (no proof either way)."""
    return raw_status in ("InsufficientProgress", "NumericalError") or (
        raw_status == "MaxIterations" and not solver.refine)


def _solve_one(qp: TrajectoryQP, opt: PlannerOptions) -> tuple[np.ndarray | None, int, bool]:
    """Control points solving ``qp`` (or ``None``), the iterations spent, and whether a
    failure was the solver's (a stall, not a proof of infeasibility).

    A stall, or an "almost solved" point off the equalities, is retried with the settings of
    :func:`_retries`, in turn, until one solves; a proof of infeasibility, or a solve that
    ran out of iterations with refinement on (or out of time), is not retried.
    """
    result: tuple[np.ndarray | None, int, bool] = run_solves(_solve_one_steps(qp, opt))
    return result


def _solve_one_steps(qp: TrajectoryQP, opt: PlannerOptions,
                     ) -> Generator[ClarabelSolve, None, tuple[np.ndarray | None, int, bool]]:
    """:func:`_solve_one` as :data:`~swarmsync.solvers.Solves` (its Clarabel solves are
    run by the caller)."""
    iterations = 0
    for solver in _and_retries(opt.solver):
        sol = yield from trajectory_qp_solves(qp, solver)
        iterations += sol.iterations
        resid = None if sol.x is None else qp.equality_residual(sol.x)
        if sol.x is not None and resid is not None and not _off_equalities(resid):
            return qp.control_points(_meet_equalities(qp, sol.x, resid)), iterations, False
        if resid is None and not _stalled(sol.raw_status, solver):
            break  # a proof of infeasibility, or a limit reached: no retry
    return None, iterations, sol.status != "infeasible"


def _off_equalities(resid: np.ndarray) -> bool:
    """Whether an equality residual is beyond :data:`_EQUALITY_SLACK`."""
    return bool(np.abs(resid).max(initial=0.0) > _EQUALITY_SLACK)


def _solve(qp: TrajectoryQP, opt: PlannerOptions,
           log: _Programs | None = None) -> np.ndarray | None:
    cps, iterations, _ = _solve_one(qp, opt)
    if log is not None:
        log.add(qp, iterations)
    return cps


def _solve_all(qps: Sequence[TrajectoryQP | Callable[[], TrajectoryQP]], opt: PlannerOptions,
               log: _Programs | None = None, deadline: float = math.inf,
               ) -> list[np.ndarray | None]:
    """Solve independent programs, on ``opt.threads`` threads (Clarabel releases the GIL).

    A program may be given as a function that builds it: it is then built on the worker,
    while the other workers solve.  Results come back in order and do not depend on the
    thread count.  Each program's solves stop at ``deadline`` (a :func:`time.perf_counter`
    time), if that comes before their own time limit.
    """
    return [cps for cps, _ in _solve_all_outcomes(qps, opt, log, deadline=deadline)]


def _solve_all_outcomes(qps: Sequence[TrajectoryQP | Callable[[], TrajectoryQP]],
                        opt: PlannerOptions, log: _Programs | None = None,
                        solve_ahead: bool = False, deadline: float = math.inf,
                        poll: Callable[[], None] | None = None,
                        ) -> list[tuple[np.ndarray | None, bool]]:
    """:func:`_solve_all`, with whether each failure was a solver stall.

    With ``solve_ahead`` the programs are built and set up on this thread and only
    Clarabel's solves are handed to workers, one fewer than the threads
    (:func:`_solve_ahead`: for many small programs; no ``deadline`` there).  ``poll``, when
    given, is called before each program is built here, and what it raises ends the call
    (the planner's time budget; with workers building, programs are not built here).
    """
    def run(item: TrajectoryQP | Callable[[], TrajectoryQP]) -> tuple[TrajectoryQP, Any]:
        qp = _built(item)
        return qp, _solve_one(qp, _until(opt, deadline))

    def polled(item: TrajectoryQP | Callable[[], TrajectoryQP],
               ) -> tuple[TrajectoryQP, Any]:
        if poll is not None:
            poll()
        return run(item)

    threads = worker_threads(opt.threads)
    if threads <= 1 or len(qps) <= 1:
        results = [polled(item) for item in qps]
    elif not solve_ahead:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            results = list(pool.map(run, qps))
    else:
        results = _solve_ahead(qps, opt, threads - 1, poll)
    if log is not None:
        for qp, (_, iterations, _) in results:
            log.add(qp, iterations)
    return [(cps, stalled) for _, (cps, _, stalled) in results]


def _until(opt: PlannerOptions, deadline: float) -> PlannerOptions:
    """``opt`` with its solver's time limit cut to what is left until ``deadline`` (a
    :func:`time.perf_counter` time), when that is less."""
    left = deadline - time.perf_counter()
    if left >= opt.solver.time_limit:
        return opt
    return replace(opt, solver=replace(opt.solver, time_limit=max(left, 1e-3)))


def _built(item: TrajectoryQP | Callable[[], TrajectoryQP]) -> TrajectoryQP:
    """A program, or the program a function builds."""
    return item if isinstance(item, TrajectoryQP) else item()


def _solve_ahead(qps: Sequence[TrajectoryQP | Callable[[], TrajectoryQP]],
                 opt: PlannerOptions, workers: int, poll: Callable[[], None] | None = None,
                 ) -> list[tuple[TrajectoryQP, tuple[np.ndarray | None, int, bool]]]:
    """:func:`_solve_one` of every program, in order, with the Clarabel solves on ``workers``
    threads: this thread builds each program, sets up its solves and reads their results,
    while the workers solve the ones before; when they fall behind, it solves too.

    The assembly of a small program, Clarabel's set-up and the reading of its solution hold
    the GIL; the solve does not, and takes less time than they do.  Run whole on the
    workers, programs were built side by side at half speed each, and a worker whose solve
    ended waited for the GIL (up to the interpreter's 5 ms switch interval) while another
    built: two threads were no faster than one below 400 variables.  Here only the solves
    are handed over.  Stage 6 alone, in one process, interleaved with the code before (two
    threads, medians): the paper 10.0 ms instead of 11.2 ms, 64 drones 171 ms instead of
    227 ms, 128 drones 587 ms instead of 756 ms, 256 drones the same (2.3 s).  At most
    ``2 workers + 1`` solves are set up at once, so that a fleet's programs are not all in
    memory; with that many waiting, this thread solves the next one itself.  ``poll`` is
    called before each program is built; what it raises ends the call, and the solves set
    up and not started are not run.
    """
    out: list[Any] = [None] * len(qps)
    flying: deque[tuple[int, TrajectoryQP, Solves, _Handover]] = deque()
    with ThreadPoolExecutor(max_workers=workers) as pool:

        def advance(k: int, qp: TrajectoryQP, steps: Solves) -> None:
            """Run program k on to its next solve (handed over), or to its end."""
            try:
                step = next(steps)
            except StopIteration as done:
                out[k] = (qp, done.value)
                return
            handover = _Handover(step)
            pool.submit(handover.run)
            flying.append((k, qp, steps, handover))

        def land() -> None:
            """Run the oldest program on from its solve, solving a waiting one meanwhile."""
            if not flying[0][3].done.is_set():
                for *_, handover in flying:
                    if handover.run():
                        break
            k, qp, steps, handover = flying.popleft()
            handover.result()
            advance(k, qp, steps)

        try:
            for k, item in enumerate(qps):
                if poll is not None:
                    poll()
                qp = _built(item)
                advance(k, qp, _solve_one_steps(qp, opt))
                while len(flying) > 2 * workers or (flying and flying[0][3].done.is_set()):
                    land()
            while flying:
                land()
        except BaseException:  # (an error, or an interrupt): the waiting solves are not run
            for *_, handover in flying:
                handover.cancel()
            raise
    return out


class _Handover:
    """A Clarabel solve set up on one thread, run by whichever thread claims it first."""

    def __init__(self, step: ClarabelSolve) -> None:
        self.step = step
        self.done = threading.Event()
        self._claim = threading.Lock()
        self._error: BaseException | None = None

    def run(self) -> bool:
        """Solve, unless another thread has claimed the solve; whether this one did."""
        if not self._claim.acquire(blocking=False):
            return False
        try:
            self.step.solve()
        except BaseException as e:  # (re-raised on the thread that reads the result)
            self._error = e
        finally:
            self.done.set()
        return True

    def cancel(self) -> None:
        """Make sure the solve is not run, unless it has started."""
        if self._claim.acquire(blocking=False):
            self.done.set()

    def result(self) -> None:
        """Wait for the solve; raise what it raised."""
        self.done.wait()
        if self._error is not None:
            raise self._error


def _meet_equalities(qp: TrajectoryQP, x: np.ndarray, resid: np.ndarray) -> np.ndarray:
    """Project ``x`` onto the equality constraints (boundary states, C2 continuity), given
    its residual ``b - A x`` there.

    Interior-point solutions meet equalities only to the solver's tolerance (looser still for
    an "almost solved" status); the least-norm correction ``A' (A A')^-1 (b - A x)`` makes
    continuity exact while moving control points by far less than the planning margins.
    """
    a_eq, _ = qp.equalities
    nv = a_eq.shape[1]
    if np.abs(resid).max(initial=0.0) < 1e-13:
        return x[:nv]
    factor = _gram_factor(a_eq)
    with _GRAM_LOCK:  # SuperLU does not promise that concurrent solves are safe
        step = a_eq.T @ factor.solve(resid)
    return x[:nv] + step


#: Factorisations of ``A_eq A_eq'`` by the exact bytes of ``A_eq``: the equality rows of
#: every drone on one grid are the same matrix (only the pinned values differ, in ``b``), so
#: a plan factors a few of them instead of one per program.  Only programs of at most
#: ``_GRAM_MAX_VARIABLES`` are kept (per-drone ones: a group's rows are its own, and its
#: factorisation large), at most ``_GRAM_CACHED`` of them.
_GRAM_FACTORS: dict[bytes, Any] = {}
_GRAM_LOCK = threading.Lock()
_GRAM_CACHED = 64
_GRAM_MAX_VARIABLES = 10_000


def _gram_factor(a_eq: Any) -> Any:
    """The sparse LU factorisation of ``a_eq a_eq'`` (cached, see :data:`_GRAM_FACTORS`)."""
    from scipy.sparse.linalg import splu

    if a_eq.shape[1] > _GRAM_MAX_VARIABLES:
        return splu((a_eq @ a_eq.T).tocsc())
    key = b"".join([np.asarray(a_eq.shape, dtype=np.int64).tobytes(), a_eq.indptr.tobytes(),
                    a_eq.indices.tobytes(), a_eq.data.tobytes()])
    factor = _GRAM_FACTORS.get(key)
    if factor is None:
        factor = splu((a_eq @ a_eq.T).tocsc())
        with _GRAM_LOCK:
            if len(_GRAM_FACTORS) >= _GRAM_CACHED:
                _GRAM_FACTORS.clear()
            _GRAM_FACTORS[key] = factor
    return factor


def _lazy_limits(opt: PlannerOptions) -> PlannerOptions:
    """``opt`` with the limit cones generated lazily (``initial_cone_rounds``), as the
    per-drone programs and the lane re-plans (:func:`_lane_order`) solve them."""
    return replace(opt, solver=replace(opt.solver, cone_rounds=opt.initial_cone_rounds))


def _solve_each(prob: TrajectoryProblem, opt: PlannerOptions, log: _Programs | None = None,
                poll: Callable[[], None] | None = None,
                ) -> tuple[np.ndarray | None, list[int], bool]:
    """Every drone's program without relative constraints, solved on its own.

    The programs are independent (the cost is a sum over drones), and each is posed on
    merged pieces of the drone's own (``opt.initial_piece_time``,
    :func:`~swarmsync.trajopt.coarse_problem`): the other drones' breakpoints are no use to
    it.  Cut back into the grid's pieces, every flight is one of the stage-6 program on the
    grid, the median drone's within 0.1 % of its optimum there and a few 2-22 % above it
    (fleets of 16 drones, ``dense`` seed 67 and ``open`` seed 0: a wait merged into fewer
    pieces has less room to shape).  At 64 drones the program is a third of the size, and
    the stage takes 40 % less time.  A drone whose merged program fails is solved on the
    grid.

    Returns the (N, K, n + 1, 2) control points, ``[]`` and ``False``; or ``None``, the
    drones whose programs failed, and whether every failure was a solver stall (no proof
    that the corridors cannot be followed within the limits by the arrival time).
    """
    own = [subproblem(prob, [d]) for d in range(prob.n_drones)]
    span = max(1, int(opt.initial_piece_time / prob.grid.piece_duration + 1e-9))
    coarse = [coarse_problem(p, span) for p in own]

    def program(p: TrajectoryProblem) -> Callable[[], TrajectoryQP]:
        return lambda: build_trajectory_qp(p)

    lazy = _lazy_limits(opt)
    outcomes = _solve_all_outcomes([program(p) for p, _ in coarse], lazy, log,
                                   solve_ahead=True, poll=poll)
    flights: list[np.ndarray | None] = [
        None if cps is None else refined_control_points(cps, parts)[0]
        for (cps, _), (_, parts) in zip(outcomes, coarse, strict=True)]
    stalled = [stall for _, stall in outcomes]
    # a drone whose merged program fails is solved on the grid (unless it was the grid's)
    again = [d for d, f in enumerate(flights)
             if f is None and len(coarse[d][1]) < prob.grid.n_pieces]
    retried = _solve_all_outcomes([program(own[d]) for d in again], lazy, log, poll=poll)
    for d, (cps, stall) in zip(again, retried, strict=True):
        flights[d] = None if cps is None else cps[0]
        stalled[d] = stall
    failed = [d for d, f in enumerate(flights) if f is None]
    if failed:
        return None, failed, all(stalled[d] for d in failed)
    return np.stack([f for f in flights if f is not None]), [], False


def _lane_order(prob: TrajectoryProblem, initial: np.ndarray, radii: np.ndarray,
                corners: np.ndarray, bounds: tuple[float, float, float, float],
                opt: PlannerOptions, log: _Programs | None = None,
                candidates: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                ) -> tuple[np.ndarray, list[int]]:
    """References that agree with the order of every narrow lane, and the drones re-planned.

    Pairs whose references overtake in a lane too narrow to pass
    (:func:`~swarmsync.relative_corridors.lane_reversals`) are re-planned together with
    their own relative corridors (which keep the drone that came in first ahead), one
    program per connected set of such pairs, and take the solution as their reference:
    the normals of every other pair are then chosen from positions that respect the
    lane's order.  Where such a program fails, the drones keep their references (the
    trajectory program is what decides feasibility; this only chooses normals).  A
    re-planned reference is no longer its drone's optimum alone, only a feasible flight
    of its corridors; the decomposition treats it as any other reference.  ``candidates``:
    the fleet's :func:`~swarmsync.relative_corridors.candidate_pieces`, when the caller has
    them.
    """
    pairs = np.array(lane_reversals(initial, radii, corners, bounds, opt.rsfc, candidates),
                     dtype=np.int64).reshape(-1, 2)
    if len(pairs) == 0:
        return initial, []
    n = prob.n_drones
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    groups = [np.flatnonzero(label == c).tolist() for c in np.unique(label[pairs[:, 0]])]
    pinned = pinned_control_points(prob)

    def program(members: list[int]) -> Callable[[], TrajectoryQP]:
        def build() -> TrajectoryQP:
            rel = build_relative_constraints(initial[members], radii[members],
                                             corners[members], bounds, opt.rsfc,
                                             pinned=pinned)
            return build_trajectory_qp(subproblem(prob, members), rel)
        return build

    lazy = _lazy_limits(opt)
    out, moved = initial.copy(), []
    for members, cps in zip(groups, _solve_all([program(g) for g in groups], lazy, log),
                            strict=True):
        if cps is not None:
            out[members] = cps
            moved.extend(members)
    return out, sorted(moved)


def _solve_lazily(
    prob: TrajectoryProblem, rel: RelativeConstraints, deferred: RelativeConstraints,
    opt: PlannerOptions, clock: _Clock, log: _Programs,
) -> tuple[np.ndarray | None, RelativeConstraints]:
    """Solve with the near relative constraints, adding back deferred ones the solution nears.

    A deferred piece comes back when the solution is within ``margin`` of its half-plane; after
    ``lazy_rounds`` rounds every remaining one is imposed.
    The verifier checks the final plan whatever happens here.
    """
    for _ in range(opt.lazy_rounds):
        qp = build_trajectory_qp(prob, rel)
        clock.lap("qp_build")
        cps = _solve(qp, opt, log)
        clock.lap("qp_solve")
        if cps is None or len(deferred) == 0:
            return cps, rel
        close = deferred.margins(cps) < opt.rsfc.margin
        if not close.any():
            return cps, rel
        rel = concat_constraints(rel, deferred.select(close))
        deferred = deferred.select(~close)
    qp = build_trajectory_qp(prob, concat_constraints(rel, deferred))
    cps = _solve(qp, opt, log)
    clock.lap("qp_solve")
    return cps, concat_constraints(rel, deferred)


def _elastic_blame(prob: TrajectoryProblem, rel: RelativeConstraints,
                   opt: PlannerOptions) -> list[int]:
    """Indices of relative constraints an elastic solve has to violate, worst first.

    The elastic program is always feasible when the corridors are; its last iterate is used
    even when the solver stops early (the diagnosis only needs to know who is to blame).
    None without relative constraints (a group that failed against the half-planes of the
    drones around it has none among its own drones).
    """
    if len(rel) == 0:
        return []
    qp = build_trajectory_qp(prob, rel, elastic=True)
    # the linear part first (simplex, fast): it names the pairs when the corridors alone
    # cannot separate them, which is the usual case
    lin = solve_linear_part(qp.problem, time_limit=opt.diagnosis_time_limit)
    if lin.x is not None:
        blamed = _worst(lin.x[-len(rel):] * qp.scale)
        if blamed:
            return blamed
    sol = solve_trajectory_qp(qp, replace(opt.solver, time_limit=opt.diagnosis_time_limit))
    x = sol.x if sol.x is not None else sol.last_iterate
    if x is None:
        return []
    return _worst(x[-len(rel):] * qp.scale)


def _worst(slack: np.ndarray) -> list[int]:
    worst = np.argsort(-slack, kind="stable")
    return [int(m) for m in worst if slack[m] > 1e-3]


def plan_detailed(sc: Scenario, options: PlannerOptions | None = None) -> PlanResult:
    """Plan ``sc`` and return the plan with every intermediate result.

    Raises
    ------
    NoPathError, InfeasiblePlanError
        When no verified plan can be found (or none within ``options.time_budget``:
        ``constraint="time_budget"``); the message names the drones, goals, pairs or
        zones and the stage.
    ScenarioError
        When the common arrival time (forced, or what the limits give) would be more than
        :data:`~swarmsync.scenario.MAX_ARRIVAL_TIME`.
    TypeError
        ``sc`` is not a :class:`~swarmsync.scenario.Scenario` or ``options`` not a
        :class:`PlannerOptions` (or ``None``).
    """
    _check_arguments("plan_detailed", sc, options)
    planner = _Planner(sc, options or PlannerOptions())
    route = planner.route()
    return planner.verified(*planner.fly_spread(route))


def _check_arguments(func: str, sc: Any, options: Any) -> None:
    """Refuse a scenario or options of another type (a path, a dict of settings)."""
    argument(func, "sc", sc, Scenario, "a Scenario (from load_scenario or parse_scenario)")
    if options is not None:
        argument(func, "options", options, PlannerOptions, "a PlannerOptions or None")


@dataclass(frozen=True)
class _Route:
    """Stages 1-4 of a plan: where each drone flies, and through which corridors."""

    roadmap: Roadmap
    assignment: Assignment
    arrivals: np.ndarray
    paths: list[np.ndarray]
    corridors: list[Corridors]
    lengths: list[np.ndarray]  # per drone, its segments' lengths [m]
    widths: list[np.ndarray]  # per drone, its corridors' widths across the path [m]
    table: PathTable  # the search's paths (to spread them, see _Planner.spread)

    @classmethod
    def of(cls, roadmap: Roadmap, assignment: Assignment, arrivals: np.ndarray,
           paths: list[np.ndarray], corridors: list[Corridors], table: PathTable) -> _Route:
        return cls(roadmap=roadmap, assignment=assignment, arrivals=arrivals, paths=paths,
                   corridors=corridors,
                   lengths=[np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths],
                   widths=[np.linalg.norm(c.corners[:, 3] - c.corners[:, 0], axis=1)
                           for c in corridors], table=table)


@dataclass(frozen=True)
class _Flight:
    """Stages 5-8 of the attempt that planned: its grid and program, the per-drone flights
    (the reference), the fleet's flights and the relative constraints they meet."""

    grid: TimeGrid
    problem: TrajectoryProblem
    initial: np.ndarray
    control_points: np.ndarray
    relative: RelativeConstraints
    candidates: RelativeConstraints  # every relative constraint found, before the split
    decomposition: Decomposition | None
    manoeuvre: dict[str, Any] | None


#: Approach directions around every goal with which the planner tries again, in turn, where
#: the goals cannot hold the fleet through fewer (:meth:`_Planner.route`).  24 are 15
#: degrees apart: 3 m drones on a ring of 10 m need 41 degrees, and take 45 (8 drones; 12
#: directions give 60, 6 drones).  72 are 5 degrees apart, so that any spacing is met to
#: within a few degrees; each try that the goals still cannot hold ends before the
#: assignment's program, which the fewest directions that suffice keep small.  After them
#: the same again with short approaches (``RoadmapOptions.short_approaches``): a goal near
#: the world's edge or near zones keeps the directions whose approach node does not fit at
#: its full distance.
FINER_BEARINGS = (24, 72)


def _directions(options: RoadmapOptions) -> str:
    """How many approach directions ``options`` gives each goal, for the log."""
    return (f"{options.approach_bearings} approach directions"
            f"{' with short approaches' if options.short_approaches else ''}")


class _Planner:
    """One plan of a scenario: the stages in order, and the recovery ladder's attempts
    (:meth:`fly`), timed by one clock and counting the programs solved."""

    def __init__(self, sc: Scenario, opt: PlannerOptions) -> None:
        self.sc, self.opt = sc, opt
        self.clock = _Clock()
        self.log = _Programs()
        self.stats: dict[str, Any] = {}
        self.ids = sc.drone_ids
        self.ladder = _Ladder(opt, _first_rung(opt, len(sc.drones)), sc.arrival_time)
        # the group and window programs solved, by program (see solve)
        self.solved: dict[bytes, np.ndarray | None] = {}
        # group and window programs: capped in iterations and time
        self.capped = replace(opt, solver=replace(opt.solver, max_iter=opt.group_iterations,
                                                  time_limit=opt.group_time_limit,
                                                  cone_rounds=opt.window_cone_rounds))

    def route(self) -> _Route:
        """Stages 1-4: roadmap, paths, assignment and corridors.

        Where the goals cannot hold the fleet through the roadmap's approach directions
        (``roadmap.approach_bearings``), the first three stages run again with each of
        :data:`FINER_BEARINGS` that is more, in turn: twelve directions 30 degrees apart
        hold six 3 m drones on a ring of 10 m, while 45 degrees apart hold eight.  Then
        they run with those directions again, with short approaches
        (``roadmap.short_approaches``): a goal 4 m from the world's edge has no approach
        node at 40 m on half its bearings, but has some closer in.  A try with short
        approaches is left out where every goal kept every bearing without them (the same
        roadmap, refused again).
        """
        sc, opt, clock = self.sc, self.opt, self.clock
        first = opt.roadmap
        finer = [replace(first, approach_bearings=b) for b in FINER_BEARINGS
                 if b > first.approach_bearings]
        tries = [first, *finer]
        if not first.short_approaches:
            tries += [replace(o, short_approaches=True) for o in finer or [first]]
        whole: set[int] = set()  # bearings at which every goal kept every approach node
        refused: InfeasiblePlanError | None = None
        for options in tries:
            if options.short_approaches and options.approach_bearings in whole:
                continue  # (nothing to shorten: the same roadmap)
            if refused is not None:
                _log.info("the goals do not hold the fleet: trying %s", _directions(options))
            rm = build_roadmap(sc, options)
            clock.lap("roadmap")
            if not any(rm.lost_bearings(g) for g in range(len(sc.goals))):
                whole.add(options.approach_bearings)
            try:
                table, asg = self._assign(rm)
                break
            except InfeasiblePlanError as e:
                if e.constraint != "capacity":
                    raise
                refused = e
                clock.lap("assignment")
        else:
            assert refused is not None
            raise refused
        if options.approach_bearings != first.approach_bearings:
            self.stats["approach_bearings"] = options.approach_bearings
        if options.short_approaches != first.short_approaches:
            self.stats["short_approaches"] = True
        arrivals = _arrival_points(sc, rm, asg)
        _check_arrivals(sc, arrivals)
        clock.lap("assignment")
        paths = _paths(sc, rm, table, asg, arrivals)
        clock.lap("search")
        # (at 512 drones the assignment's LP can end just before the budget does, and the
        # paths and corridors take a second more)
        self._within_budget("search", "before the first attempt")
        return _Route.of(rm, asg, arrivals, paths, self._corridors(paths), table)

    def _assign(self, rm: Roadmap) -> tuple[PathTable, Assignment]:
        """Stages 2-3 on roadmap ``rm``: its path table and the assignment, timed."""
        sc, opt, clock = self.sc, self.opt, self.clock
        table = search_paths(rm, opt.search)
        clock.lap("search")
        self._within_budget("assignment", "before the first attempt")
        try:  # (HiGHS stops where the time budget ends: at 1,024 drones it runs for minutes)
            asg = assign_goals(sc, rm, table, opt.assignment, time_limit=self._left())
        except InfeasiblePlanError as e:
            if e.constraint != "time_budget":
                raise
            raise self._spent("assignment") from None
        return table, asg

    def _corridors(self, paths: list[np.ndarray]) -> list[Corridors]:
        """Stage 4: the corridors of ``paths``, timed."""
        sc, opt = self.sc, self.opt
        corridors = build_corridors(paths, sc.drone_radii, sc.zone_centers, sc.zone_radii,
                                    sc.bounds, opt.roadmap.margin, opt.corridors)
        self.clock.lap("corridors")
        return corridors

    def spread(self, route: _Route) -> _Route | None:
        """``route`` with drones re-routed off crowded roadmap edges
        (:func:`~swarmsync.search.spread_paths`; the same goals, approaches and arrival
        points), or ``None`` when no edge is crowded or no drone could move."""
        asg = route.assignment
        nodes, moved = spread_paths(route.roadmap, route.table, asg.goal, asg.slot,
                                    self.opt.search)
        if not moved:
            return None
        paths = _paths(self.sc, route.roadmap, route.table, asg, route.arrivals, nodes)
        self.clock.lap("search")
        self.stats["paths_spread"] = moved
        return _Route.of(route.roadmap, asg, route.arrivals, paths, self._corridors(paths),
                         route.table)

    def fly_spread(self, route: _Route) -> tuple[_Route, _Flight]:
        """:meth:`fly` along ``route``; when its ladder ends without a plan, a second ladder
        along the paths spread off crowded edges (:meth:`spread`).  The route flown and its
        flight.

        The shortest paths crowd a few gaps (at 256 drones, seeds 8 and 13 failed every
        attempt on groups of 60-90 drones there; spread, they plan).  Spread from the first
        attempt they plan worse on other seeds (256 drones seeds 0, 1, 2 and 7 needed 2-4
        attempts instead of 1-2, seed 4 failed), so the spread paths are the fallback of a
        failed ladder only: a plan found on the shortest paths is the same.

        Raises
        ------
        InfeasiblePlanError
            When both ladders end without a plan (the diagnosis of the second, naming every
            attempt), when the first does and no edge is crowded (its diagnosis), or when
            the time budget is spent (no second ladder).
        """
        try:
            return route, self.fly(route, last=False)
        except _LadderEnded:
            spread = self.spread(route)
            if spread is None:
                ladder = self.ladder
                raise _infeasible(self.sc, ladder.attempts, ladder.failure, self.opt) from None
        moved, limit = self.stats["paths_spread"], self.opt.search.crowd_limit
        note = (f"the shortest paths did not plan: {moved} drones re-routed off roadmap "
                f"edges that more than {limit} drones shared, and the ladder again")
        _log.info("%s", note)
        tried = self.ladder.attempts
        self.ladder = _Ladder(self.opt, _first_rung(self.opt, len(self.sc.drones)),
                              self.sc.arrival_time)
        self.ladder.attempts = [*tried, note]
        return spread, self.fly(spread)

    def build(self, *args: Any, **kwargs: Any) -> TrajectoryQP:
        """A trajectory program (:func:`~swarmsync.trajopt.build_trajectory_qp`), timed."""
        qp = build_trajectory_qp(*args, **kwargs)
        self.clock.lap("qp_build")
        return qp

    def solve(self, qps: list[TrajectoryQP]) -> list[np.ndarray | None]:
        """Group and window programs, solved with the capped settings, timed; a program
        the plan has solved before (the same one, bit for bit, :func:`_program_key`) is
        not solved again, nor twice in one call.  Each solve stops where the time budget
        ends, if that comes first: the check after the call then ends the plan (a group
        program of 201 drones at 256 drones ran for its whole time limit)."""
        keys = [_program_key(qp) for qp in qps]
        first: dict[bytes, int] = {}  # each new program's first place
        for at, key in enumerate(keys):
            if key not in self.solved:
                first.setdefault(key, at)
        todo = list(first.values())
        # (each solve stops where the budget ends)
        deadline = time.perf_counter() + self._left()
        for at, cps in zip(todo, _solve_all([qps[at] for at in todo], self.capped, self.log,
                                            deadline), strict=True):
            if cps is not None:
                cps.setflags(write=False)  # (handed out again, to any later caller)
            self.solved[keys[at]] = cps
        self.log.reused += len(qps) - len(todo)
        self.clock.lap("qp_solve")
        self._within_budget("qp_solve")
        return [self.solved[key] for key in keys]

    def _proved(self) -> None:
        """After a proof of the decomposed solve: its time is solving."""
        self.clock.lap("qp_solve")
        self._within_budget("qp_solve")

    def _within_budget(self, stage: str, where: str | None = None) -> None:
        """Raise once ``opt.time_budget`` is spent (called between stages and solver calls
        on the planning thread; the solvers themselves are given what is left, see
        :attr:`PlannerOptions.time_budget`).

        Raises
        ------
        InfeasiblePlanError
            ``constraint="time_budget"``, at ``stage``; the message says ``where`` (default:
            in the attempt being made) and the reasons of the attempts made.
        """
        if self._left() < 0.0:
            raise self._spent(stage, where)

    def _left(self) -> float:
        """Seconds left of ``opt.time_budget`` (``inf`` without one; below 0 once spent)."""
        return self.opt.time_budget - self.clock.elapsed()

    def _spent(self, stage: str, where: str | None = None) -> InfeasiblePlanError:
        """The error of a spent time budget, at ``stage`` (see :meth:`_within_budget`)."""
        budget = self.opt.time_budget
        spent = self.clock.elapsed()
        where = where or (f"in attempt {self.ladder.made}" if self.ladder.made else
                          "before the first attempt")
        attempts = self.ladder.attempts
        stopped = (f"no plan within the time budget of {budget:g} s "
                   f"(PlannerOptions.time_budget): stopped at {spent:.{1 if spent >= 1 else 3}f} "
                   f"s, {where} ({stage})")
        fix = "; raise time_budget (swarmsync plan --time-budget) to let the planner go on"
        tried = f"; attempts that did not plan: {'; '.join(attempts)}" if attempts else ""
        return InfeasiblePlanError(stopped + tried + fix, stage=stage, constraint="time_budget",
                                   attempts=attempts, reason=stopped + fix)

    def fly(self, route: _Route, last: bool = True) -> _Flight:
        """Stages 5-8, attempt after attempt along the recovery ladder, until one plans.

        Raises
        ------
        InfeasiblePlanError
            When the ladder ends without a plan (its diagnosis names the drones to blame).
        _LadderEnded
            Instead, when the ladder ends without a plan and it is not the ``last``: the
            diagnosis (seconds to minutes at 256 drones) is left for the caller to make.
        """
        sc, opt, lim, ids = self.sc, self.opt, self.sc.limits, self.ids
        ladder = self.ladder
        goal_ids = [sc.goals[g].id for g in route.assignment.goal]
        deconfliction = _Deconfliction(route.paths, sc.drone_radii, route.widths, lim,
                                       opt.threads, lambda: self._within_budget("timing"),
                                       opt.acceleration_weight)
        while True:
            self._within_budget("timing", f"before attempt {ladder.made + 1}")
            if not ladder.next_attempt():
                if not last:
                    raise _LadderEnded
                raise _infeasible(sc, ladder.attempts, ladder.failure, opt)
            timing = ladder.timing
            flights = ladder.begin()
            flown, flown_rounds = None, 0
            if flights is not None:  # the attempt before, rescheduled from its flights
                grid, flown, flown_rounds = flights
            else:
                grid = build_time_grid(route.lengths, lim.cruise_speed, lim.max_speed,
                                       lim.max_acceleration, ladder.arrival_time, timing, ids,
                                       goal_ids)
                if ladder.made == 1:
                    _check_arrival_time(sc, grid.arrival_time)
            crowded: list[list[int]] = []
            _log.info("attempt %d: %d drones, %s", ladder.made, len(ids),
                      _attempt_label(grid, timing, flown is not None),
                      extra={"attempt": ladder.made})
            # a crowded lane ends this attempt (below), except the last
            lane_check = opt.lane_capacity_check and not ladder.last()
            if opt.deconflict:
                # once a lane has been crowded, its entries are shared out and kept: drones
                # rescheduled one at a time crowd it again
                keep = timing.keep_lane_entries or ladder.lanes_crowded
                # rescheduling from flights is repair rounds alone, from the grid they flew
                sweeps = timing.repair_sweeps if flown is None else flown_rounds
                grid, moved = deconfliction.run(grid, timing, keep, ladder.suspects, sweeps,
                                                crowded, lane_check, flown)
                self.stats["rescheduled_drones"] = moved
                self.stats["repair_rounds"] = sweeps  # asked for (they stop when idle)
                ladder.lanes_crowded = ladder.lanes_crowded or bool(crowded)
                self._within_budget("timing")
            if crowded and lane_check:
                self._crowded(route, grid, timing, crowded)
                self.clock.lap("timing")
                continue
            final, manoeuvre = _arrival_manoeuvre(route.paths, route.arrivals, grid, opt,
                                                  lim.max_acceleration, lim.max_speed,
                                                  route.corridors)
            prob = TrajectoryProblem(
                starts=sc.starts, arrivals=route.arrivals, grid=grid,
                corridors=route.corridors, degree=opt.degree,
                max_speed=lim.max_speed * opt.limit_factor,
                max_acceleration=lim.max_acceleration * opt.limit_factor, bounds=sc.bounds,
                final_piece=final, pace=_pace(route.lengths, grid),
                acceleration_weight=opt.acceleration_weight,
            )
            prob = replace(prob, jerk_reference=jerk_reference(prob))
            self.clock.lap("timing")
            flight = self._trajectories(route, prob, timing, flown is not None)
            if flight is not None:
                return replace(flight, manoeuvre=manoeuvre)

    def _crowded(self, route: _Route, grid: TimeGrid, timing: TimingOptions,
                 crowded: list[list[int]]) -> None:
        """Fail the attempt whose narrow lane is crowded: drones would enter it in the same
        piece (found before any repair round runs).  On to the next rung (more time) without
        the trajectory programs, which at 256 drones took minutes to fail."""
        ladder, lim = self.ladder, self.sc.limits
        lane = listed([self.ids[d] for d in crowded[0]])
        ladder.failed(f"a narrow lane of {len(crowded[0])} drones ({lane}) has fewer "
                      f"entry pieces than drones on "
                      f"{_attempt_label(grid, replace(timing, repair_sweeps=0))}",
                      grid, retime=True, crowded=True)
        stretch = ladder.arrival_time
        if stretch is not None:  # half the stretch, or what the lanes need
            ladder.whole = stretch
            half = grid.arrival_time + 0.5 * (stretch - grid.arrival_time)
            ladder.suspects = frozenset(d for lane in crowded for d in lane)
            ladder.arrival_time = _uncrowded_time(route.paths, route.lengths, route.widths,
                                                  self.sc.drone_radii, lim, ladder.timing,
                                                  half, stretch, suspects=ladder.suspects)

    def _trajectories(self, route: _Route, prob: TrajectoryProblem, timing: TimingOptions,
                      from_flights: bool) -> _Flight | None:
        """Stages 6-8 of one attempt: the per-drone flights, the relative constraints and
        the fleet's program (decomposed, or joint); ``None`` when the attempt failed (then
        recorded on the ladder)."""
        sc, opt, clock, log, ladder, ids = (self.sc, self.opt, self.clock, self.log,
                                            self.ladder, self.ids)
        grid = prob.grid
        # drones that cannot be separated get later arrivals past the ladder's end in a
        # fleet whose failed attempt is a proof and takes seconds (separation_rungs)
        apart = "separation" if len(ids) <= opt.joint_drones else ""
        initial, lonely, stalled = _solve_each(prob, opt, log,
                                               lambda: self._within_budget("initial"))
        clock.lap("initial")
        if initial is None:
            names = listed([ids[d] for d in lonely])
            what = (f"the solver stalled on the programs of {names}" if stalled
                    else f"{names} cannot follow the corridors")
            # (a pair to blame from an earlier attempt is kept)
            blame = (_Failure(prob, None, grid, lonely, stalled=stalled)
                     if ladder.failure is None or ladder.failure.relative is None else None)
            ladder.failed(f"{what} on {_attempt_label(grid, timing)}", grid, retime=True,
                          suspects=frozenset(lonely), failure=blame,
                          stretch="" if stalled else "limits")
            return None
        corners = np.stack([route.corridors[i].corners[grid.segment[i]]
                            for i in range(len(ids))])
        # the pairs and pieces whose corridors may meet: the same for every reference
        candidates = candidate_pieces(corridor_boxes(corners, sc.bounds), sc.drone_radii)
        initial, in_order = _lane_order(prob, initial, sc.drone_radii, corners, sc.bounds,
                                        opt, log, candidates)
        self.stats["lane_order_repaired"] = [ids[d] for d in in_order]
        clock.lap("initial")
        self._within_budget("initial")
        rel_all = build_relative_constraints(initial, sc.drone_radii, corners, sc.bounds,
                                             opt.rsfc, pinned=pinned_control_points(prob),
                                             candidates=candidates)
        rel, deferred = rel_all.split_far(opt.rsfc.reach)
        clock.lap("rsfc")
        cps, decomposition = None, None
        if opt.decompose:
            # a fleet beyond the joint program fails the attempt either way when a group
            # fails: the proof with the cones would only word its message, and whole-flight
            # groups after failed windows planned nothing the next attempt did not
            # (BENCHMARKS.md, 2026-12-17, the fourth session); on the last attempt both run
            # (its failure is the error)
            exhaustive = len(ids) <= opt.joint_drones or ladder.last()
            cps, rel_dec, decomposition = solve_decomposed(
                prob, initial, rel, deferred, self.solve, self.build, opt.rsfc.margin,
                opt.lazy_rounds, pad=opt.window_pad, loose=opt.loose_split,
                loose_drones=opt.loose_drones, proof_iterations=opt.group_iterations,
                proved=self._proved,
                time_left=self._left, conic_proof=exhaustive, hold=opt.window_holds,
                whole_flights=exhaustive)
            clock.lap("qp_solve")
            if cps is not None:
                rel = rel_dec
            elif decomposition.proven_infeasible or len(ids) > opt.joint_drones:
                # the group's own constraints have no solution: neither has the joint
                # program; or the joint program is beyond reach
                group = decomposition.failed or []
                why = ("cannot all be separated" if decomposition.proven_infeasible else
                       f"could not be separated (the joint program of {len(ids)} drones "
                       "is not tried)")
                ladder.failed(f"drones {listed([ids[d] for d in group])} {why} on "
                              f"{_attempt_label(grid, timing, from_flights)}", grid,
                              flights=initial, suspects=frozenset(group),
                              failure=_Failure(prob, rel_dec, grid, [], group,
                                               reference=initial), stretch=apart)
                return None
        if cps is None:
            cps, rel = _solve_lazily(prob, rel, deferred, opt, clock, log)
            if decomposition is not None:
                decomposition = replace(decomposition, fallback=True)
        if cps is None:
            ladder.failed(f"joint program not solved on {_attempt_label(grid, timing)}", grid,
                          suspects=frozenset(),
                          failure=_Failure(prob, rel, grid, [], reference=initial),
                          stretch=apart)
            return None
        for _ in range(opt.relinearise):
            rel2 = build_relative_constraints(cps, sc.drone_radii, corners, sc.bounds, opt.rsfc,
                                              strategy="max-margin",
                                              pinned=pinned_control_points(prob),
                                              candidates=candidates)
            cps2 = _solve(build_trajectory_qp(prob, rel2), opt, log)
            clock.lap("qp_solve")
            if cps2 is None:
                break
            cps, rel = cps2, rel2
        return _Flight(grid=grid, problem=prob, initial=initial, control_points=cps,
                       relative=rel, candidates=rel_all, decomposition=decomposition,
                       manoeuvre=None)

    def verified(self, route: _Route, flight: _Flight) -> PlanResult:
        """Stage 9: the plan, checked by the independent verifier, with its statistics.

        Raises
        ------
        InfeasiblePlanError
            When the plan fails verification (a planner bug).
        """
        sc, opt, clock, log, stats = self.sc, self.opt, self.clock, self.log, self.stats
        grid, cps, rel = flight.grid, flight.control_points, flight.relative
        base_t = sc.arrival_time if sc.arrival_time is not None else \
            max(float(s.sum()) for s in route.lengths) / sc.limits.cruise_speed
        if grid.arrival_time > base_t * (1 + 1e-9):
            stats["arrival_time_extended"] = {"from": base_t, "to": grid.arrival_time}
        stats["recovery"] = self.ladder.attempts
        stats["arrival_manoeuvre"] = flight.manoeuvre
        plan_obj = _make_plan(sc, route.assignment, route.arrivals, route.paths, grid, cps,
                              stats)
        report = verify_plan(sc, plan_obj, opt.verify)
        clock.lap("verify")
        if not report.ok:
            raise InfeasiblePlanError(
                "the optimised plan failed independent verification (a planner bug, please "
                "report): " + "; ".join(v.message for v in report.violations[:3]),
                stage="verify",
                constraint=report.violations[0].kind,
            )
        seconds = {name: 0.0 for name in STAGES} | clock.seconds
        seconds["total"] = float(sum(clock.seconds.values()))
        n = len(self.ids)
        plan_obj.stats.update({
            "stage_seconds": {k: round(v, 6) for k, v in seconds.items()},
            "solver": {"name": "clarabel", "programs": log.programs,
                       "iterations": log.iterations, "variables": log.largest[0],
                       "constraints": log.largest[1], "reused": log.reused},
            "decomposition": (None if flight.decomposition is None
                              else flight.decomposition.summary()),
            "rsfc": {"pairs": rel.n_pairs, "all_pairs": n * (n - 1) // 2,
                     "constraints": len(rel), "candidates": len(flight.candidates)},
            "pieces": grid.n_pieces,
            "jerk_cost": jerk_cost(cps, grid.piece_duration),
            # (None without a pair of drones, or without a zone: JSON has no infinity)
            "min_separation_ratio": finite_or_none(report.min_separation_ratio),
            "min_clearance": finite_or_none(float(np.min(report.min_clearance, initial=math.inf))),
        })
        return PlanResult(plan=plan_obj, roadmap=route.roadmap, assignment=route.assignment,
                          paths=route.paths, corridors=route.corridors, grid=grid,
                          initial=flight.initial, relative=rel, problem=flight.problem,
                          decomposition=flight.decomposition, report=report)


def _check_arrival_time(sc: Scenario, arrival_time: float) -> None:
    """Refuse a common arrival time above :data:`~swarmsync.scenario.MAX_ARRIVAL_TIME`:
    invalid input, limits too low for the scenario's distances (a forced ``arrival_time``
    is held to it when the scenario is read)."""
    if arrival_time > MAX_ARRIVAL_TIME:
        raise ScenarioError(
            f"the common arrival time would be {arrival_time:.0f} s, more than "
            f"{MAX_ARRIVAL_TIME:.0f} s (three hours); raise limits.cruise_speed or "
            "limits.max_acceleration, or shorten the flights", source=sc.name, field="limits")


class _Deconfliction:
    """The deconfliction of a plan's attempts (:func:`~swarmsync.timing.deconflict_waypoints`)
    and what carries over from one attempt to the next: the close pairs of the paths (the
    same on every attempt), and the last prioritised pass with its inputs."""

    def __init__(self, paths: list[np.ndarray], radii: np.ndarray, widths: list[np.ndarray],
                 limits: Limits, threads: int | None,
                 within_budget: Callable[[], None] | None = None,
                 acceleration_weight: float = 0.0) -> None:
        self.paths, self.radii, self.widths = paths, radii, widths
        self.acceleration_weight = acceleration_weight
        self.limits, self.threads, self.within_budget = limits, threads, within_budget
        self.close = CloseRuns()
        # the last prioritised pass: its inputs, the grid it started from, and its grid
        self.passed: tuple[tuple[TimingOptions, bool, frozenset[int] | bool], TimeGrid,
                           TimeGrid] | None = None

    def run(self, grid: TimeGrid, timing: TimingOptions, keep: bool,
            suspects: frozenset[int], sweeps: int, crowded: list[list[int]],
            stop_when_crowded: bool, flown: np.ndarray | None) -> tuple[TimeGrid, int]:
        """The attempt's grid and the drones whose schedule changed; the drones of crowded
        lanes are appended to ``crowded``.

        ``keep``: keep the lanes' shared-out entries; ``suspects``: the drones the attempt
        before failed on, whose parting lanes are taken (where they join any, otherwise the
        deconfliction is the same without them); ``flown``: the per-drone flights of the
        attempt before on ``grid``, to reschedule from.  An attempt at the same arrival time
        as the one before, with repair rounds after one without them or without after one
        with them, starts from that one's prioritised pass (the same inputs give the same
        pass).
        """
        parting: frozenset[int] | bool = timing.parting_lanes and suspects
        if not parting_joins(self.paths, self.radii, self.widths, parting):
            parting = frozenset()
        same = (replace(timing, repair_sweeps=0, parting_lanes=False), keep, parting)
        start = None
        if (flown is None and self.passed is not None and self.passed[0] == same
                and _same_grid(self.passed[1], grid)):
            start = self.passed[2]
        pass_grid: list[TimeGrid] = []
        out, moved = deconflict_waypoints(
            self.paths, grid, self.radii, self.limits.cruise_speed, self.limits.max_speed,
            self.threads, sweeps=sweeps, widths=self.widths, crowded=crowded,
            keep_entries=keep, stop_when_crowded=stop_when_crowded, prioritised=start,
            prioritised_out=pass_grid, close=self.close, parting=parting, flown=flown,
            poll=self.within_budget, acceleration_weight=self.acceleration_weight)
        if flown is None:  # (one from flights has no pass of its own: the last is kept)
            self.passed = (same, grid, pass_grid[0]) if pass_grid and not crowded else None
        return out, moved


def _same_grid(a: TimeGrid, b: TimeGrid) -> bool:
    """Whether two time grids are the same (breaks and pieces' segments)."""
    return (a.arrival_time == b.arrival_time and np.array_equal(a.breaks, b.breaks)
            and np.array_equal(a.segment, b.segment))


def _pace(lengths: list[np.ndarray], grid: TimeGrid) -> np.ndarray:
    """(N, K) mean speed [m/s] the grid gives each piece: its segment's length over the
    segment's pieces."""
    pace = np.empty(grid.segment.shape)
    for i, (seg, length) in enumerate(zip(grid.segment, lengths, strict=True)):
        pieces = np.bincount(seg, minlength=len(length))
        pace[i] = (length / (np.maximum(pieces, 1) * grid.piece_duration))[seg]
    return pace


def _uncrowded_time(paths: list[np.ndarray], lengths: list[np.ndarray],
                    widths: list[np.ndarray], radii: np.ndarray, lim: Limits,
                    timing: TimingOptions, shortest: float, longest: float,
                    steps: int = 5, suspects: frozenset[int] = frozenset()) -> float:
    """The least arrival time in ``[shortest, longest]`` at which no narrow lane is crowded
    on ``timing``'s grid, to ``(longest - shortest) / 2**steps`` above it: ``longest`` when
    the lanes are crowded there too.  The lanes are those the next attempt's deconfliction
    takes: with ``timing.parting_lanes``, the parting lanes of ``suspects`` (the drones of
    the crowded lanes) as well.

    By bisection on the lane check alone (:func:`~swarmsync.timing.crowded_lanes`, a few
    milliseconds at 256 drones; ``shortest`` is taken as crowded).  A lane holds more
    drones the longer the flight: each segment then needs fewer pieces, which leaves more
    spare ones to enter by.  After a crowded lane the planner asks for at least half its
    stretch (``shortest``): the least time the lanes need alone was too tight elsewhere
    (192 drones, seed 3: 280.6 s, 0.75 % above the first, planned on the third attempt in
    74 s).  Against the whole stretch (1.25), the plans arrive sooner: 256 drones seed 0 at
    364.7 s instead of 403.8 s in about the same time (18.4-20.5 against 17.7-18.9 s); seed 9
    at 402.9 s on its second attempt in 47 s instead of 420 s on its third in 44 s; 192
    drones seed 3 at 314.3 s on its third attempt in 15.4 s instead of 348.1 s on its second
    in 9.4 s.  Seeds that fail either way fail as soon (192 drones seed 7, 280 s) or sooner
    (256 drones seed 8, 90 s instead of 101-120 s).  The ladder's last rung, the finer grid,
    still gets the whole stretch: at 256 drones seed 8 it was still solving after 20
    minutes at 395.5 s, where at 415 s its groups are proven inseparable in 38 s.
    """
    def crowded(t: float) -> bool:
        grid = build_time_grid(lengths, lim.cruise_speed, lim.max_speed, lim.max_acceleration,
                               t, timing)
        return bool(crowded_lanes(paths, grid, radii, lim.max_speed, widths,
                                  timing.parting_lanes and suspects))

    if crowded(longest):
        return longest
    lo, hi = shortest, longest
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if crowded(mid):
            lo = mid
        else:
            hi = mid
    return hi


def _attempt_label(grid: TimeGrid, timing: TimingOptions, retimed: bool = False) -> str:
    """An attempt in the recovery log: ``"80 pieces, T = 228.6 s"``, and whether the
    deconfliction's repair rounds ran (and from the flights of the attempt before)."""
    if retimed:
        return (f"{grid.n_pieces} pieces, T = {grid.arrival_time:.1f} s, rescheduled from "
                "the flights of the attempt before")
    rounds = ", with repair rounds" if timing.repair_sweeps else ""
    return f"{grid.n_pieces} pieces, T = {grid.arrival_time:.1f} s{rounds}"


#: The last step of the recovery ladder (:func:`_next_rung`): the finer grid.
_FINER = 3


def _first_rung(opt: PlannerOptions, n_drones: int) -> TimingOptions:
    """The timing options of the ladder's first attempt: the caller's, with the repair
    rounds for a fleet of ``repair_from_drones`` drones or more (:func:`_next_rung` then
    keeps the arrival time without them)."""
    timing = opt.timing
    if n_drones >= opt.repair_from_drones and timing.repair_sweeps < opt.recovery_sweeps:
        return replace(timing, repair_sweeps=opt.recovery_sweeps)
    return timing


def _next_rung(rung: int, timing: TimingOptions, grid: TimeGrid, opt: PlannerOptions,
               retime: bool = False, crowded: bool = False, whole: float | None = None
               ) -> tuple[int, TimingOptions, float | None]:
    """The recovery ladder after a failed attempt on rung ``rung``: the next rung, its
    timing options and its arrival time.

    1. The same arrival time with the deconfliction's repair rounds, after drones that could
       not be separated (the prioritised pass can leave drones of one stream no slot); it is
       skipped after a failure that needs more time (``retime``: a crowded lane, a drone
       that cannot follow its corridors), and when the caller's rounds are as many already
       (it would repeat the attempt).  When the first attempt had the rounds and the caller
       did not ask for them (``repair_from_drones``), this step runs without them instead:
       on some fleets the prioritised pass alone separates drones the rounds do not.
    2. A longer arrival time, with the repair rounds; after a ``crowded`` lane without them
       first: the lane's entries are then shared out and kept, which is what the rounds
       would otherwise have to find one drone at a time, and at 256 drones the rounds were
       60 % of the deconfliction (11.5 of 19.2 s) on an attempt that plans without them.
       If that attempt fails on drones that cannot be separated, step 1 adds the rounds at
       its arrival time.
    3. A grid twice as fine as well, without them (on twice the pieces they cost twice as
       much, and at 256 drones they led the decomposition to the whole-fleet program
       instead of a proof of infeasibility, 326 s instead of 113 s).  After a crowded lane
       step 2 may have taken less than the whole stretch (:func:`_uncrowded_time`); this
       step keeps at least ``whole``, the time that stretch gave.

    Every attempt after the first also takes narrow segments that start together and part
    at their ends as one lane (``parting_lanes``, see
    :func:`~swarmsync.timing.deconflict_waypoints`), where a lane has one of the drones the
    attempt before failed on (the caller passes them).  On the first attempt they change
    plans that pass both ways (of the 64-drone sample's seeds 0-39, 10 have such lanes:
    one planned on the first attempt instead of the fourth, another on the second instead
    of the first), so they are kept for the attempts that follow a failure; taken for every
    drone there, they lost two 256-drone seeds (12 and 13) that plan without them, and
    seed 13 plans again when they are taken for the failed drones alone.
    """
    timing = replace(timing, parting_lanes=True)
    base = opt.timing.repair_sweeps  # what the caller asked for on every attempt
    sweeps = max(base, opt.recovery_sweeps)
    if rung == 0 and not retime and timing.repair_sweeps > base:
        # the first attempt had the rounds (_first_rung): the same time without them
        return 1, replace(timing, repair_sweeps=base), grid.arrival_time
    if rung != 1 and rung < _FINER and not retime and timing.repair_sweeps < sweeps:
        return max(rung, 1), replace(timing, repair_sweeps=sweeps), grid.arrival_time
    if rung <= 1:
        rounds = base if crowded else sweeps
        return 2, replace(timing, repair_sweeps=rounds), grid.arrival_time * opt.time_stretch
    # (a grid of MAX_PIECES already gets finer by its piece duration alone)
    finer = replace(timing, piece_duration=timing.piece_duration / 2,
                    max_pieces=min(2 * timing.max_pieces, MAX_PIECES), repair_sweeps=base)
    return rung + 1, finer, max(grid.arrival_time, whole or 0.0)


@dataclass
class _Ladder:
    """The recovery ladder between the attempts of one plan.

    The rung (:func:`_next_rung`) with its timing options and arrival time; what the failed
    attempts leave for the next: their reasons, the failure to report, the drones they
    failed on (``suspects``: the parting lanes of the next, :func:`_next_rung`), the whole
    stretch after a crowded lane (the finer grid keeps it) and whether a lane was crowded
    (its entries are then kept); and the attempt rescheduled from the flights of one whose
    drones could not be separated, once a plan and not counted as a rung.
    """

    opt: PlannerOptions
    timing: TimingOptions
    arrival_time: float | None
    rung: int = 0
    made: int = 0  # attempts made, the one from flights included
    attempts: list[str] = field(default_factory=list)
    failure: _Failure | None = None
    suspects: frozenset[int] = frozenset()
    whole: float | None = None
    lanes_crowded: bool = False
    # the attempt from flights: to make (its grid, the flights and its repair rounds), made
    retime: tuple[TimeGrid, np.ndarray, int] | None = None
    retimed: bool = False
    # where the ladder goes if the attempt from flights fails too
    resume: dict[str, Any] | None = None
    stretched: int = 0  # attempts past the ladder's end on longer times (failed())
    stretching: bool = False  # whether the next attempt is one of them
    coarse: TimingOptions | None = None  # the timing of the rung before the finer grid

    def next_attempt(self) -> bool:
        """Whether another attempt is to be made.  After a failed attempt from flights the
        ladder goes on as if it had not run: its failure would otherwise pick other suspects,
        and so other lanes, for the next.  A rung whose arrival time would be above
        :data:`~swarmsync.scenario.MAX_ARRIVAL_TIME` ends the ladder, and says so in
        ``attempts``: its grid's pieces would be minutes long, and the plan hours to verify
        (a stretch of a forced 9.5 s by a million took 24 GB before it was killed)."""
        if self.resume is not None and self.retime is None:
            for name, value in self.resume.items():
                setattr(self, name, value)
            self.resume = None
        if not (self.stretching or self._within(self.rung)):
            return False
        if (self.arrival_time or 0.0) > MAX_ARRIVAL_TIME:
            self.attempts.append(f"not attempted: T = {self.arrival_time:.1f} s, more than "
                                 f"MAX_ARRIVAL_TIME ({MAX_ARRIVAL_TIME:.0f} s)")
            return False
        return True

    def begin(self) -> tuple[TimeGrid, np.ndarray, int] | None:
        """Count the attempt; the grid, flights and repair rounds it reschedules from, if it
        is the attempt from flights."""
        self.made += 1
        flights, self.retime = self.retime, None
        return flights

    def _within(self, rung: int) -> bool:
        """Whether one more attempt, on ``rung``, is within the ladder's rungs."""
        return self.made - self.retimed < self.opt.recovery_rungs and rung <= _FINER

    def last(self) -> bool:
        """Whether the attempt being made is the ladder's last rung (or past it)."""
        return self.made - self.retimed >= self.opt.recovery_rungs or self.rung >= _FINER

    def failed(self, reason: str, grid: TimeGrid, retime: bool = False, crowded: bool = False,
               flights: np.ndarray | None = None, suspects: frozenset[int] | None = None,
               failure: _Failure | None = None, stretch: str = "") -> None:
        """Record the attempt on ``grid`` as failed, with the drones it failed on and the
        failure to report (when given), and step the ladder (``retime`` and ``crowded`` as
        in :func:`_next_rung`; a crowded lane's arrival time is then the caller's to choose,
        from the stretch).  ``flights``: the attempt's per-drone flights, when its drones
        could not be separated; the first time, the same rung runs again, rescheduled from
        them (when the planner asks for it and there are repair rounds to run).
        ``stretch``: a failure that a later arrival may cure, ``"limits"`` (drones that
        cannot follow their corridors) or ``"separation"`` (drones that cannot be
        separated); where the ladder ends there, up to ``limit_rungs`` or
        ``separation_rungs`` attempts follow, each at
        ``time_stretch`` times the arrival time before: for the limits on the grid of the
        rung before the finer one, for the separation on the finer one."""
        if suspects is not None:
            self.suspects = suspects
        if failure is not None:
            self.failure = failure
        self.attempts.append(reason)
        _log.info("attempt %d did not plan: %s", self.made, reason)
        step = _next_rung(self.rung, self.timing, grid, self.opt, retime=retime,
                          crowded=crowded, whole=None if crowded else self.whole)
        if step[0] == _FINER and self.rung < _FINER:
            self.coarse = self.timing
        rungs = {"limits": self.opt.limit_rungs, "separation": self.opt.separation_rungs,
                 "": 0}[stretch]
        after: dict[str, Any] = dict(zip(("rung", "timing", "arrival_time"), step, strict=True))
        stretching = (self.stretched < rungs
                      and (self.stretched > 0 or not self._within(step[0])))
        after |= {"stretching": stretching, "stretched": self.stretched + int(stretching)}
        if stretching:  # the same rung, a later arrival
            limits = stretch == "limits" and self.rung == _FINER and self.coarse is not None
            after |= {"rung": self.rung, "timing": self.coarse if limits else self.timing,
                      "arrival_time": grid.arrival_time * self.opt.time_stretch}
        rounds = max(self.timing.repair_sweeps, self.opt.recovery_sweeps)
        if (flights is not None and self.opt.deconflict and self.opt.retime_flights
                and not self.retimed and rounds > 0):
            # the same attempt from its flights first; then on as decided here
            self.retime, self.retimed = (grid, flights, rounds), True
            self.resume = after | {"suspects": self.suspects, "failure": self.failure,
                                   "whole": self.whole, "lanes_crowded": self.lanes_crowded}
            return
        for name, value in after.items():
            setattr(self, name, value)


def _infeasible(sc: Scenario, attempts: list[str],
                failure: _Failure | None, opt: PlannerOptions) -> InfeasiblePlanError:
    """The error for a scenario the ladder could not plan, naming the pair or drone to blame
    (its message ends with the attempts, also given apart: ``attempts`` and ``reason``)."""
    tried = "; ".join(attempts)

    def error(reason: str, stage: str, constraint: str = "",
              drones: Sequence[str] = ()) -> InfeasiblePlanError:
        return InfeasiblePlanError(f"{reason}; tried: {tried}", stage=stage,
                                   constraint=constraint, drones=drones, attempts=attempts,
                                   reason=reason)

    if failure is None:
        return error("no feasible trajectory", "joint_qp")
    prob, rel, grid = failure.problem, failure.relative, failure.grid
    if rel is None:
        names = [sc.drones[d].id for d in failure.lonely]
        who = ", ".join(names) if names else "the fleet"
        if failure.stalled:
            return error(
                f"the solver could not finish the programs of {who} (numerical trouble, not a "
                "proof that no trajectory exists; please report the scenario)",
                "initial", "solver", names)
        later = ("set a later arrival_time" if sc.arrival_time is not None
                 else "lower limits.cruise_speed (a later arrival)")
        return error(
            f"{who} cannot follow {'its' if len(names) == 1 else 'their'} corridors within "
            "max_speed and max_acceleration by the arrival time (tight turns between "
            f"keep-out zones): {later}, raise limits.max_acceleration or widen the gaps "
            "around the turns", "initial", "limits", names)
    if failure.group is not None:
        rel = group_constraints(rel, failure.group, prob.n_drones)
        blamed = _elastic_blame(subproblem(prob, failure.group), rel, opt)
        group = np.asarray(failure.group)
        rel = replace(rel, i=group[rel.i], j=group[rel.j])  # back to fleet indices
    else:
        blamed = _elastic_blame(prob, rel, opt)
    if not blamed and failure.group is not None:
        # the diagnosis (within its time limit) singles out no pair: the group is the answer
        names = [sc.drones[d].id for d in failure.group]
        return error(f"drones {listed(names)} cannot all be separated (no single pair to "
                     f"blame){_where_they_meet(sc, prob, rel, grid, failure.reference)}",
                     "joint_qp", "separation",
                     names)
    if not blamed:
        return error("no feasible joint trajectory", "joint_qp", "separation")
    m = blamed[0]
    i, j = int(rel.i[m]), int(rel.j[m])
    pk = sorted(int(rel.piece[b]) for b in blamed if int(rel.i[b]) == i and int(rel.j[b]) == j)
    t0, t1 = grid.breaks[pk[0]], grid.breaks[pk[-1] + 1]
    piece = f"piece {pk[0]}" if len(pk) == 1 else f"pieces {pk[0]}-{pk[-1]}"
    where = _around(sc, _middle(prob, grid, [i] * len(pk) + [j] * len(pk), pk * 2,
                                failure.reference))
    return error(f"drones {sc.drones[i].id} and {sc.drones[j].id} cannot be separated in "
                 f"{piece} (t = {t0:.1f}-{t1:.1f} s){where}: their corridors leave no room to "
                 "pass", "joint_qp", "separation", [sc.drones[i].id, sc.drones[j].id])


def _middle(prob: TrajectoryProblem, grid: TimeGrid, drones: list[int], pieces: list[int],
            reference: np.ndarray | None = None) -> np.ndarray:
    """The median of where ``drones[m]`` fly in ``pieces[m]``: in their ``reference`` flights
    ((N, K, m, 2) control points) when given, else at the centres of their corridors (a
    corridor runs the length of a path's segment: a first one of a few hundred metres put
    two drones that cannot be separated at their starts 160 m from them)."""
    if reference is not None:
        return np.median([reference[d, k].mean(axis=0)
                          for d, k in zip(drones, pieces, strict=True)], axis=0)
    return np.median([prob.corridors[d].corners[grid.segment[d][k]].mean(axis=0)
                      for d, k in zip(drones, pieces, strict=True)], axis=0)


def _around(sc: Scenario, point: np.ndarray) -> str:
    """Where ``point`` is, for a message: ``" around (x, y) m, between keep-out zones Z3 and
    Z17"`` (the two zones whose edges are nearest), ``" ..., next to keep-out zone Z3"``
    with one zone, ``" around (x, y) m"`` without any."""
    x, y = (round(float(v)) for v in point)  # (whole metres; no "-0")
    text = f" around ({x}, {y}) m"
    if not sc.zones:
        return text
    edge = np.linalg.norm(sc.zone_centers - point, axis=1) - sc.zone_radii
    near = [sc.zone_id(int(k)) for k in np.argsort(edge, kind="stable")[:2]]
    if len(near) == 1:
        return f"{text}, next to keep-out zone {near[0]}"
    return f"{text}, between keep-out zones {near[0]} and {near[1]}"


def _where_they_meet(sc: Scenario, prob: TrajectoryProblem, rel: RelativeConstraints,
                     grid: TimeGrid, reference: np.ndarray | None = None) -> str:
    """Where and when the drones of relative constraints ``rel`` (fleet indices) come too
    close in their reference flights, for a message: ``" where their corridors meet at
    t = a-b s around (x, y) m, between keep-out zones Z3 and Z17"`` (the middle 80 % of
    those times, where their ``reference`` flights are then, or the middle of their
    corridors without them (:func:`_middle`), and the zones nearest it, :func:`_around`),
    or ``""`` when the reference breaks none of them.  A group too large
    for a single pair to blame is a crowd, and the map shows it there."""
    if rel.reference_margin is None:
        return ""
    breached = rel.select(rel.reference_margin < 0.0)
    if not len(breached):
        return ""
    pieces = breached.piece.tolist()
    middle = _middle(prob, grid, breached.i.tolist() + breached.j.tolist(), pieces * 2,
                     reference)
    first, last = np.quantile(breached.piece, [0.1, 0.9])
    t0, t1 = grid.breaks[int(first)], grid.breaks[int(last) + 1]
    return f" where their corridors meet at t = {t0:.0f}-{t1:.0f} s{_around(sc, middle)}"


def _make_plan(sc: Scenario, asg: Assignment, arrivals: np.ndarray, paths: list[np.ndarray],
               grid: TimeGrid, cps: np.ndarray, stats: dict[str, Any]) -> Plan:
    drones = []
    for d, dr in enumerate(sc.drones):
        c = cps[d].copy()
        # Pin the boundary states exactly (the solver meets them to its tolerance).
        c[0, :3] = sc.starts[d]
        c[-1, -3:] = arrivals[d]
        drones.append(DronePlan(
            id=dr.id, goal=sc.goals[int(asg.goal[d])].id, radius=float(dr.radius),
            arrival_point=arrivals[d].copy(), path=paths[d],
            trajectory=BezierTrajectory(breaks=grid.breaks.copy(), control_points=c),
        ))
    return Plan(scenario=sc.name, arrival_time=float(grid.arrival_time), drones=tuple(drones),
                stats=stats)


def plan(sc: Scenario, options: PlannerOptions | None = None) -> Plan:
    """Plan scenario ``sc``: a verified, simultaneous-arrival plan for every drone.

    Raises
    ------
    NoPathError, InfeasiblePlanError
        When no verified plan exists, or none was found within ``options.time_budget``
        (``constraint="time_budget"``); the error names the cause.
    TypeError
        ``sc`` is not a :class:`~swarmsync.scenario.Scenario` or ``options`` not a
        :class:`PlannerOptions` (or ``None``).
    """
    _check_arguments("plan", sc, options)
    return plan_detailed(sc, options).plan
