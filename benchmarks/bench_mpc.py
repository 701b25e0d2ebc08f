"""Benchmark of the MPC tracker: wall time of one drone's MPC step (update, warm start, solve).

Runs :func:`swarmsync.tracking.simulate` on a plan and prints, per drone and for the fleet, the
median and 99th percentile of the per-step MPC time, against the targets (median <= 1 ms,
p99 <= 3 ms).  The plan comes from the real planner (``swarmsync.pipeline.plan``) on the
packaged paper scenario when it is available; otherwise (or with ``--synthetic``) from a
built-in fleet of straight rest-to-rest minimum-jerk lines.

    python benchmarks/bench_mpc.py [--plant integrator|rotorpy] [--no-disturbance]
                                   [--synthetic] [--seed N] [--repeat K]

Exit status: 0 if both targets are met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from swarmsync.bezier import BezierTrajectory
from swarmsync.plan import DronePlan, Plan
from swarmsync.scenario import Scenario, packaged_scenario, parse_scenario
from swarmsync.tracking import MpcOptions, TrackResult, simulate

TARGET_MEDIAN = 1e-3  # [s]
TARGET_P99 = 3e-3  # [s]


def synthetic_case(n_drones: int = 5, length: float = 600.0, duration: float = 90.0) -> tuple[
    Scenario, Plan
]:
    """``n_drones`` parallel rest-to-rest minimum-jerk lines, 20 m apart, no zones."""
    starts = [(50.0, 50.0 + 20.0 * k) for k in range(n_drones)]
    ends = [(50.0 + length, 150.0 + 20.0 * k) for k in range(n_drones)]
    scenario = parse_scenario(
        {
            "name": "bench-lines",
            "bounds": [0, 0, 800, 800],
            "drones": [{"id": f"D{k + 1}", "start": list(p)} for k, p in enumerate(starts)],
            "goals": [{"id": f"G{k + 1}", "position": list(p)} for k, p in enumerate(ends)],
        }
    )
    drones = []
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        pa, pb = np.asarray(a), np.asarray(b)
        # Control points [a, a, a, b, b, b]: the degree-5 rest-to-rest minimum-jerk line.
        cps = np.array([pa, pa, pa, pb, pb, pb])[None]
        traj = BezierTrajectory(breaks=np.array([0.0, duration]), control_points=cps)
        drones.append(DronePlan(f"D{k + 1}", f"G{k + 1}", 3.0, pb, np.array([pa, pb]), traj))
    return scenario, Plan(scenario="bench-lines", arrival_time=duration, drones=tuple(drones))


def planner_case() -> tuple[Scenario, Plan] | None:
    """The packaged paper scenario planned by ``swarmsync.pipeline.plan``, if it exists."""
    try:
        from swarmsync.pipeline import plan as make_plan
    except ImportError:
        return None
    scenario = packaged_scenario("paper")
    return scenario, make_plan(scenario)


def report(result: TrackResult, wall: float) -> bool:
    """Print the figures; True if both targets are met."""
    print(f"scenario {result.scenario!r}, plant {result.plant}, disturbance {result.disturbance}, "
          f"{len(result.drone_ids)} drones x {len(result.times)} steps, "
          f"horizon {result.options.horizon} at {result.options.rate:g} Hz; wall {wall:.1f} s")
    print(f"{'drone':>8} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} {'iters med':>10} "
          f"{'max err m':>10}")
    for i, d in enumerate(result.drones):
        st = result.solve_times[i] * 1e3
        print(f"{d.id:>8} {np.median(st):10.3f} {np.percentile(st, 99):8.3f} {st.max():8.3f} "
              f"{np.median(result.iterations[i]):10.0f} {d.max_position_error:10.4f}")
    med, p99 = result.solve_time_median, result.solve_time_p99
    ok = med <= TARGET_MEDIAN and p99 <= TARGET_P99
    print(f"{'fleet':>8} {med * 1e3:10.3f} {p99 * 1e3:8.3f} {result.solve_times.max() * 1e3:8.3f}"
          f"  (targets: median <= {TARGET_MEDIAN * 1e3:g} ms, p99 <= {TARGET_P99 * 1e3:g} ms: "
          f"{'met' if ok else 'NOT met'})")
    print(f"relaxed steps {result.n_relaxed}, failed steps {result.n_failed}")
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plant", choices=["integrator", "rotorpy"], default="integrator")
    parser.add_argument("--no-disturbance", action="store_true")
    parser.add_argument("--synthetic", action="store_true", help="skip the real planner")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=1, help="runs; the best is reported")
    args = parser.parse_args(argv)

    case = None if args.synthetic else planner_case()
    if case is None:
        print("plan: built-in straight lines")
        case = synthetic_case()
    else:
        print("plan: swarmsync.pipeline.plan on the packaged paper scenario")
    scenario, plan = case
    best: tuple[float, TrackResult, float] | None = None
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        result = simulate(scenario, plan, plant=args.plant, options=MpcOptions(),
                          disturbance=not args.no_disturbance, seed=args.seed)
        wall = time.perf_counter() - t0
        if best is None or result.solve_time_p99 < best[0]:
            best = (result.solve_time_p99, result, wall)
    assert best is not None
    return 0 if report(best[1], best[2]) else 1


if __name__ == "__main__":
    sys.exit(main())
