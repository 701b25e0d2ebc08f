"""Plan one generated fleet size over many seeds and report each seed's outcome.

Run: ``.venv/bin/python benchmarks/fleet_sample.py DRONES GOALS ZONES SEEDS [FAMILY] [OUT]
[--options JSON]``, with ``SEEDS`` a range ``0-39`` or a list ``0,3,4``; each seed is planned
with ``PlannerOptions(threads=1)`` (and the top-level planner options of ``JSON``, e.g.
``--options '{"recovery_sweeps": 1}'``), two seeds at once (one per core).  One JSON line per seed:
success, attempts, arrival time T, plan time, the recovery log and ``early``, the drones whose
plan enters the 0.5 m circle of their arrival point at least 5 s before T (and leaves it
again: see BENCHMARKS.md, 2026-12-17); the summary gives the successes, first attempts, mean
T and the early drones.  The 64-drone figures in BENCHMARKS.md used
``64 16 50 0-39``, the 128-drone ones ``128 28 77 0-11``.
"""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor


def plan_seed(args: tuple[int, int, int, int, str, dict[str, object]]) -> dict[str, object]:
    """Plan one seed; its outcome as a JSON-ready dict."""
    import swarmsync as ss
    from swarmsync.generate import generate_scenario
    from swarmsync.tracking import early_arrivals

    drones, goals, zones, seed, family, options = args
    sc = generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=seed)
    t0 = time.perf_counter()
    try:
        plan = ss.plan(sc, ss.PlannerOptions(threads=1, **options))  # type: ignore[arg-type]
    except ss.SwarmsyncError as e:
        return {"seed": seed, "ok": False, "t": round(time.perf_counter() - t0, 2),
                "error": str(e)}
    seconds = time.perf_counter() - t0
    return {"seed": seed, "ok": True, "attempts": len(plan.stats["recovery"]) + 1,
            "T": round(plan.arrival_time, 2), "t": round(seconds, 2),
            "recovery": plan.stats["recovery"], "early": early_arrivals(plan)}


def seeds_of(text: str) -> list[int]:
    """``0-39`` or ``0,3,4``."""
    if "-" in text:
        lo, hi = (int(x) for x in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(x) for x in text.split(",")]


def main(argv: list[str]) -> None:
    options: dict[str, object] = {}
    if "--options" in argv:
        at = argv.index("--options")
        options = json.loads(argv[at + 1])
        argv = argv[:at] + argv[at + 2 :]
    drones, goals, zones = (int(a) for a in argv[:3])
    seeds = seeds_of(argv[3])
    family = argv[4] if len(argv) > 4 else "open"
    out = open(argv[5], "w") if len(argv) > 5 else None
    rows = []
    with ProcessPoolExecutor(2) as pool:
        for row in pool.map(plan_seed, [(drones, goals, zones, s, family, options)
                                         for s in seeds]):
            line = json.dumps(row)
            print(line, flush=True)
            if out is not None:
                out.write(line + "\n")
                out.flush()
            rows.append(row)
    ok = [r for r in rows if r["ok"]]
    first = sum(r["attempts"] == 1 for r in ok)
    mean_t = sum(float(r["T"]) for r in ok) / max(len(ok), 1)
    early = sum(len(r["early"]) for r in ok)  # type: ignore[arg-type]
    print(f"{family}-{drones}: {len(ok)} / {len(rows)} planned, {first} on the first attempt, "
          f"mean T {mean_t:.2f} s, plan times {sum(float(r['t']) for r in rows):.1f} s in all, "
          f"{early} drones at their arrival point 5 s early or more")


if __name__ == "__main__":
    main(sys.argv[1:])
