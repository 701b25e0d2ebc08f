"""Digests of the benchmark scenarios' plans, to tell whether a change moved any plan.

Run: ``.venv/bin/python benchmarks/plan_hashes.py [--big] [--write]``.  Plans the paper
scenario and the generated scenarios below (with ``--big`` also the 256-drone benchmark,
about 20 s more) and prints a digest of each plan: its JSON form without the wall-clock
stage times and the solver's counters, which vary from run to run.  The digests are
compared with ``benchmarks/plan_hashes.json``, the record of the last accepted plans, and
the exit status is 1 when one differs; ``--write`` records the digests printed instead.

A digest depends on the installed solvers and numpy too, so compare on one machine and one
set of packages.  The ``make bench`` figures hold for the code under test only while its
digests match the ones recorded with them.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import swarmsync as ss
from swarmsync.generate import generate_scenario

RECORD = Path(__file__).with_name("plan_hashes.json")

#: (name, family, drones, goals, zones, seed); "paper" is the packaged scenario.
CASES = [("paper", "", 0, 0, 0, 0), ("open-16", "open", 16, 6, 30, 0),
         ("ring-48", "ring", 48, 16, 40, 0), ("dense-48", "dense", 48, 16, 40, 0),
         ("open-64", "open", 64, 16, 50, 0), ("open-64-s7", "open", 64, 16, 50, 7),
         ("open-128", "open", 128, 28, 77, 0)]
BIG = [("open-256", "open", 256, 48, 120, 0)]


def digest(plan: ss.Plan) -> str:
    """A digest of ``plan`` without what varies from run to run (timings, solver counts)."""
    doc = plan.to_dict()
    doc.get("stats", {}).pop("stage_seconds", None)
    doc.get("stats", {}).pop("solver", None)
    return hashlib.sha1(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:12]


def main() -> int:
    cases = CASES + (BIG if "--big" in sys.argv else [])
    record = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    now: dict[str, str] = {}
    differ = 0
    for name, family, drones, goals, zones, seed in cases:
        sc = (ss.packaged_scenario("paper") if name == "paper" else
              generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=seed))
        try:
            now[name] = digest(ss.plan(sc))
        except ss.SwarmsyncError as e:
            now[name] = f"no plan: {str(e)[:60]}"
        was = record.get(name)
        verdict = "new" if was is None else "same" if was == now[name] else f"DIFFERS (was {was})"
        differ += was is not None and was != now[name]
        print(f"{name:12s} {now[name]}  {verdict}", flush=True)
    if "--write" in sys.argv:
        RECORD.write_text(json.dumps({**record, **now}, indent=1, sort_keys=True) + "\n")
        print(f"wrote {RECORD}")
        return 0
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
