"""Plan one generated scenario and print its stage times, QP size and RSFC pruning.

Run: ``.venv/bin/python benchmarks/plan_one.py DRONES GOALS ZONES [FAMILY] [SEED] [--laps]``;
``--laps`` prints every stage as it ends (the pipeline's DEBUG log), which shows where a long
or failing run spends its time.
"""

from __future__ import annotations

import logging
import sys
import time

import swarmsync as ss
from swarmsync.generate import generate_scenario


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--laps"]
    if "--laps" in sys.argv:
        logging.basicConfig(format="%(relativeCreated)9.0f ms  %(message)s")
        logging.getLogger("swarmsync.pipeline").setLevel(logging.DEBUG)
    n, g, z = (int(a) for a in args[:3])
    family = args[3] if len(args) > 3 else "open"
    seed = int(args[4]) if len(args) > 4 else 0
    sc = generate_scenario(family, drones=n, goals=g, zones=z, seed=seed)
    t0 = time.perf_counter()
    try:
        res = ss.plan_detailed(sc)
    except ss.SwarmsyncError as e:
        print(f"{family}-{n}: no plan after {time.perf_counter() - t0:.1f} s: {e}")
        return
    st = res.plan.stats
    print(f"{family}-{n}: verified in {time.perf_counter() - t0:.1f} s, arrival at "
          f"{res.plan.arrival_time:.1f} s; stages "
          f"{ {k: round(v, 3) for k, v in st['stage_seconds'].items()} }")
    print(f"QP {st['solver']['variables']} variables, {st['solver']['constraints']} rows; RSFC "
          f"{st['rsfc']}; rescheduled drones {st.get('rescheduled_drones')}; "
          f"recovery {st['recovery']}")


if __name__ == "__main__":
    main()
