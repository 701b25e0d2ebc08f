"""Plan one generated scenario and print its stage times, QP size and RSFC pruning.

Run: ``.venv/bin/python benchmarks/plan_one.py DRONES GOALS ZONES [FAMILY] [SEED]``.
"""

from __future__ import annotations

import sys
import time

import swarmsync as ss
from swarmsync.generate import generate_scenario


def main() -> None:
    n, g, z = (int(a) for a in sys.argv[1:4])
    family = sys.argv[4] if len(sys.argv) > 4 else "open"
    seed = int(sys.argv[5]) if len(sys.argv) > 5 else 0
    sc = generate_scenario(family, drones=n, goals=g, zones=z, seed=seed)
    t0 = time.perf_counter()
    res = ss.plan_detailed(sc)
    st = res.plan.stats
    print(f"{family}-{n}: verified in {time.perf_counter() - t0:.1f} s; stages "
          f"{ {k: round(v, 3) for k, v in st['stage_seconds'].items()} }")
    print(f"QP {st['solver']['variables']} variables, {st['solver']['constraints']} rows; RSFC "
          f"{st['rsfc']}; rescheduled drones {st.get('rescheduled_drones')}; "
          f"recovery {st['recovery']}")


if __name__ == "__main__":
    main()
