"""Time this checkout's planner against another git revision's, interleaved in one process.

Run: ``.venv/bin/python benchmarks/ab.py REV CASE [RUNS]``, with ``CASE`` ``paper`` or
``FAMILY:DRONES:GOALS:ZONES:SEED`` (e.g. ``open:64:16:50:0``) and ``RUNS`` timed plans of each
(default 10).  The package of ``REV`` is extracted from git into a temporary directory under
another name (``swarmsync_rev``), both are imported, and their plans alternate run by run
after one untimed plan each; the medians and minima of the whole plan and of every stage are
printed, with whether the two plans are the same (control points and arrival time, bit for
bit).

On this shared machine the speed changes by up to a factor of two within minutes, so two
``make bench`` runs (or two processes one after the other) cannot tell a 10 % change from
the machine; plans alternating in one process see the same machine.  Both revisions share
the installed dependencies.
"""

from __future__ import annotations

import importlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ALIAS = "swarmsync_rev"


def extract(rev: str, into: Path) -> None:
    """The ``src/swarmsync`` package of git revision ``rev``, as package ``ALIAS`` in
    ``into`` (its absolute imports of ``swarmsync`` renamed, and the lazy imports of its
    public names by module name, in revisions before they were relative)."""
    blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/swarmsync"],
                          check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    (into / "src" / "swarmsync").rename(into / ALIAS)
    for path in (into / ALIAS).rglob("*.py"):
        text = path.read_text()
        path.write_text(text.replace("from swarmsync", f"from {ALIAS}")
                        .replace("import swarmsync", f"import {ALIAS}")
                        .replace('"swarmsync"', f'"{ALIAS}"')
                        .replace('f"swarmsync.', f'f"{ALIAS}.'))


def scenario(pkg: ModuleType, case: str) -> Any:
    """The scenario ``case`` built by package ``pkg``'s own code."""
    if case == "paper":
        return importlib.import_module(f"{pkg.__name__}.scenario").packaged_scenario("paper")
    family, drones, goals, zones, seed = case.split(":")
    generate = importlib.import_module(f"{pkg.__name__}.generate").generate_scenario
    return generate(family, drones=int(drones), goals=int(goals), zones=int(zones),
                    seed=int(seed))


def fingerprint(result: Any) -> bytes:
    """A plan's control points and arrival time, as bytes."""
    parts = [np.ascontiguousarray(d.trajectory.control_points).tobytes()
             for d in result.plan.drones]
    return b"".join(parts) + np.float64(result.plan.arrival_time).tobytes()


def main(argv: list[str]) -> None:
    if len(argv) < 2:
        sys.exit(__doc__)
    rev, case = argv[0], argv[1]
    runs = int(argv[2]) if len(argv) > 2 else 10
    import swarmsync

    with tempfile.TemporaryDirectory() as tmp:
        extract(rev, Path(tmp))
        sys.path.insert(0, tmp)
        other = importlib.import_module(ALIAS)
        sides = {rev: (other, scenario(other, case)),
                 "this checkout": (swarmsync, scenario(swarmsync, case))}
        prints = {name: fingerprint(pkg.plan_detailed(sc)) for name, (pkg, sc) in sides.items()}
        times: dict[str, dict[str, list[float]]] = {name: {} for name in sides}
        for _ in range(runs):
            for name, (pkg, sc) in sides.items():
                t0 = time.perf_counter()
                res = pkg.plan_detailed(sc)
                wall = time.perf_counter() - t0
                times[name].setdefault("whole", []).append(wall)
                for stage, seconds in res.plan.stats["stage_seconds"].items():
                    if stage != "total":
                        times[name].setdefault(stage, []).append(seconds)
    same = len(set(prints.values())) == 1
    print(f"{case}: {runs} plans each, interleaved; the plans are "
          f"{'the same' if same else 'DIFFERENT'}")
    stages = list(times["this checkout"])
    width = max(len(s) for s in stages)
    print(f"{'':{width}}  " + "  ".join(f"{name:>28}" for name in times))
    for stage in stages:
        cells = []
        for name in times:
            vals = times[name].get(stage, [0.0])
            cells.append(f"{statistics.median(vals) * 1e3:10.1f} ms (min {min(vals) * 1e3:8.1f})")
        print(f"{stage:{width}}  " + "  ".join(f"{c:>28}" for c in cells))


if __name__ == "__main__":
    main(sys.argv[1:])
