"""``make bench``: how fast swarmsync plans, how it scales, and against what.

    .venv/bin/python benchmarks/run.py [--quick] [--sizes 5,16,64,256] [--repeat N]
                                       [--families open[,swap]] [--timeout S] [--no-cvxpy]
                                       [--no-mpc] [--report | --no-report] [--out FILE]

Measures, on this machine:

1. the packaged paper scenario, load to verified plan (``load_scenario`` of the file, then
   ``plan_detailed``): median and min over >= 11 runs of the whole and of every stage;
2. generated scenarios (family ``open``, seed 0) at 5, 16, 64, 128 and 256 drones (3, 6,
   16, 28, 48 goals; 14, 30, 50, 77, 120 zones; 128 interpolated between the targets): the
   same, plus peak memory, the size of the joint program and the RSFC pairs kept out of all
   pairs.  Every size runs in its own subprocess with a
   time-out, so sizes don't share memory and a failure or time-out at one size is recorded
   and the run goes on;
3. baselines on the same problems (see ``baselines.py``): the joint program in cvxpy solved
   by Clarabel (its own time-limited subprocess), the KKT lower bound of the program, and
   networkx A* against ours on the same roadmap and queries; the MPC tracker through
   ``bench_mpc.py``;
4. a least-squares exponent of time against drones and against interacting pairs, and the
   figure ``docs/scaling.png``.

Writes ``benchmarks/results.json`` (``benchmarks/results-quick.json`` with ``--quick``) and,
for the default full run (or with ``--report``), ``BENCHMARKS.md`` and ``docs/scaling.png``.
Times are wall-clock medians on a shared machine: read differences below ~20 % as noise.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results.json"
RESULTS_QUICK = HERE / "results-quick.json"
REPORT = ROOT / "BENCHMARKS.md"
FIGURE = ROOT / "docs" / "scaling.png"
FORMAT = "swarmsync.bench/1"

# Generated sizes: drones -> (goals, zones); repeats fall with size so a full run stays short.
# 128 is not a target size: its goals and zones are interpolated in log-log between 64 and
# 256, a point between the two that the scaling fit can use.
SIZES: dict[int, tuple[int, int]] = {5: (3, 14), 16: (6, 30), 64: (16, 50), 128: (28, 77),
                                     256: (48, 120)}
# (64 drones: five runs, so that the median is a run after the first, which pays the imports,
# and one slow run of the shared machine does not decide the target)
REPEATS: dict[int, int] = {5: 5, 16: 5, 64: 5, 128: 1, 256: 1}
PAPER_REPEATS = 11
QUICK_REPEATS = 3
WARMUP_MAX_DRONES = 16  # an untimed warm-up run first (imports, caches) only where it is cheap
PACKAGES = ("numpy", "scipy", "highspy", "clarabel", "osqp", "cvxpy", "networkx", "matplotlib",
            "swarmsync")

# Targets of the performance issue, as (key, description).
TARGETS = {
    "paper": "paper scenario, load to verified plan <= 50 ms (median)",
    "n64": "64 drones, whole plan <= 1 s (median)",
    "n256_time": "256 drones, whole plan <= 10 s (median)",
    "n256_mem": "256 drones, peak memory <= 2 GB (max RSS of the process)",
    "kkt": "joint QP solve <= 10 x KKT bound at 64 drones",
    "cvxpy": "whole plan >= 20 x faster than cvxpy (joint QP only) wherever cvxpy finishes",
    "search": "our A* no slower than networkx.astar_path (every size)",
    "exponent": "fitted exponent of whole-plan time vs interacting pairs (reported)",
}


# -- cases -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One benchmarked problem.

    Attributes
    ----------
    name:
        ``"paper"`` or ``"{family}-{drones}"``.
    family:
        Generator family, ``None`` for the packaged paper scenario.
    drones, goals, zones, seed:
        Generator arguments (the paper's counts are filled in by the worker).
    repeat:
        Timed runs wanted (fewer are made when the time budget runs out).
    """

    name: str
    family: str | None
    drones: int
    goals: int
    zones: int
    seed: int
    repeat: int


def size_counts(drones: int) -> tuple[int, int]:
    """Goals and zones for ``drones``: the table, or log-log interpolation between its rows."""
    if drones in SIZES:
        return SIZES[drones]
    n = np.array(sorted(SIZES))
    logn = np.log(n)
    goals = np.exp(np.interp(math.log(drones), logn, np.log([SIZES[k][0] for k in n])))
    zones = np.exp(np.interp(math.log(drones), logn, np.log([SIZES[k][1] for k in n])))
    return max(1, min(drones, round(float(goals)))), max(0, round(float(zones)))


def build_cases(sizes: list[int], families: list[str], repeat: int | None) -> list[Case]:
    """The paper scenario, then every (family, size)."""
    cases = [Case("paper", None, 0, 0, 0, 0, repeat or PAPER_REPEATS)]
    for fam in families:
        for n in sizes:
            goals, zones = size_counts(n)
            reps = repeat or REPEATS.get(n, 1 if n > 64 else 3)
            cases.append(Case(f"{fam}-{n}", fam, n, goals, zones, 0, reps))
    return cases


# -- workers (each runs in its own subprocess) ------------------------------------------------


def _max_rss_mb() -> float:
    """Peak resident set size [MB] of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    """Write atomically, so a worker killed mid-write leaves the previous record."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(_clean(doc), indent=1))
    os.replace(tmp, path)


def _clean(obj: Any) -> Any:
    """Plain JSON: numpy scalars to Python, non-finite floats to ``None``."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    return obj


def _summary(values: list[float]) -> dict[str, Any]:
    return {"median": float(np.median(values)), "min": float(np.min(values)),
            "max": float(np.max(values)), "all": [float(v) for v in values]}


def _paper_path() -> Path:
    from importlib import resources

    return Path(str(resources.files("swarmsync") / "scenarios" / "paper.yaml"))


def _load_case(case: Case) -> tuple[Any, float]:
    """The case's scenario and the seconds it took to load or generate."""
    from swarmsync.generate import generate_scenario
    from swarmsync.scenario import load_scenario

    t0 = time.perf_counter()
    if case.family is None:
        sc = load_scenario(_paper_path())
    else:
        sc = generate_scenario(case.family, drones=case.drones, goals=case.goals,
                               zones=case.zones, seed=case.seed)
    return sc, time.perf_counter() - t0


def worker_plan(case: Case, out: Path, qp_path: Path | None, budget: float) -> None:
    """Time the planner on ``case``; then the re-solve and KKT bound of its joint program.

    The record is rewritten after every run, so a time-out loses only the run in progress.
    ``phase`` says what the worker was doing.
    """
    from baselines import cone_problem_to_npz, kkt_bound
    from swarmsync.pipeline import plan_detailed
    from swarmsync.scenario import load_scenario
    from swarmsync.trajopt import solve_trajectory_qp

    rec: dict[str, Any] = {"case": asdict(case), "phase": "load", "status": "running"}
    _write_json(out, rec)
    rss_start = _max_rss_mb()
    sc, load_s = _load_case(case)
    rec.update(drones=len(sc.drones), goals=len(sc.goals), zones=len(sc.zones),
               load_seconds=load_s)
    paper = case.family is None
    path = _paper_path()

    def run_once() -> tuple[Any, float, float, dict[str, float]]:
        c0, t0 = time.process_time(), time.perf_counter()
        scen = load_scenario(path) if paper else sc
        t1 = time.perf_counter()
        res = plan_detailed(scen)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        stages = {k: float(v) for k, v in res.plan.stats["stage_seconds"].items()}
        if paper:
            stages = {"load": t1 - t0, **stages}
        return res, wall, cpu, stages

    rec["phase"] = "plan"
    _write_json(out, rec)
    walls: list[float] = []
    cpus: list[float] = []
    stage_runs: list[dict[str, float]] = []
    res = None
    started = time.perf_counter()
    try:
        if case.drones <= WARMUP_MAX_DRONES:
            rec["phase"] = "warm-up"
            _write_json(out, rec)
            res, cold, _, _ = run_once()
            rec["cold_seconds"] = cold
            rec["phase"] = "plan"
        for k in range(case.repeat):
            spent = time.perf_counter() - started
            if k > 0 and spent + max(walls) > budget:
                rec["repeats_cut"] = f"time budget {budget:g} s reached after {k} runs"
                break
            res, wall, cpu, stages = run_once()
            walls.append(wall)
            cpus.append(cpu)
            stage_runs.append(stages)
            rec.update(runs=len(walls), whole=_summary(walls), whole_cpu=_summary(cpus))
            _write_json(out, rec)
    except Exception as e:  # the planner's failure is a result, not a crash of the benchmark
        rec.update(status="failed", error=f"{type(e).__name__}: {e}",
                   failed_after_seconds=time.perf_counter() - started - sum(walls),
                   peak_rss_mb=_max_rss_mb(), rss_delta_mb=_max_rss_mb() - rss_start)
        rec["phase"] = "done"
        _write_json(out, rec)
        return
    assert res is not None
    names = list(dict.fromkeys(k for s in stage_runs for k in s))
    rec["stages"] = {k: _summary([s.get(k, 0.0) for s in stage_runs]) for k in names}
    peak = _max_rss_mb()
    rec.update(status="ok", peak_rss_mb=peak, rss_start_mb=rss_start,
               rss_delta_mb=peak - rss_start)
    stats = res.plan.stats
    joint = res.joint_program()
    prob = joint.problem
    rec["qp"] = {"variables": prob.n_variables, "constraints": prob.n_constraints,
                 "nnz_A": int(prob.A.nnz), "nnz_P": int(prob.P.nnz),
                 "equalities": prob.n_zero, "inequalities": prob.n_nonneg,
                 "cones": prob.n_soc3, "rows": dict(joint.counts),
                 "pieces": stats.get("pieces")}
    rec["solved"] = dict(stats.get("solver", {}))
    rec["decomposition"] = stats.get("decomposition")
    rec["rsfc"] = dict(stats.get("rsfc", {}))
    rec["recovery"] = list(stats.get("recovery", []))
    rec["arrival_time_extended"] = stats.get("arrival_time_extended")
    rec["phase"] = "re-solve"
    _write_json(out, rec)

    # One joint solve of the final program alone: the stage time may sum several solves
    # (recovery rungs), this is the figure the KKT bound and cvxpy compare against.
    solves = []
    sol = None
    for _ in range(3 if rec["stages"].get("qp_solve", {}).get("median", 0.0) < 2.0 else 1):
        t0 = time.perf_counter()
        sol = solve_trajectory_qp(joint)
        solves.append(time.perf_counter() - t0)
    assert sol is not None
    rec["resolve"] = {"seconds": float(np.median(solves)), "min": float(np.min(solves)),
                      "iterations": sol.iterations, "status": sol.status,
                      "objective": sol.objective}
    rec["phase"] = "kkt"
    _write_json(out, rec)
    rec["kkt"] = kkt_bound(prob, repeat=5 if prob.n_variables < 50_000 else 2).to_dict()
    if qp_path is not None:
        cone_problem_to_npz(prob, str(qp_path), blocks=joint.shape[0])
        rec["qp_file"] = str(qp_path)
    rec["phase"] = "done"
    _write_json(out, rec)


def worker_search(case: Case, out: Path) -> None:
    """Our A* against networkx on the case's roadmap (start-to-goal queries)."""
    from baselines import compare_search, search_queries
    from swarmsync.roadmap import build_roadmap

    rec: dict[str, Any] = {"case": asdict(case), "phase": "search", "status": "running"}
    _write_json(out, rec)
    sc, _ = _load_case(case)
    rm = build_roadmap(sc)
    cmp = compare_search(rm, search_queries(rm, limit=200, seed=case.seed))
    rec.update(status="ok", phase="done", search=cmp.to_dict())
    _write_json(out, rec)


def worker_cvxpy(qp_path: Path, out: Path) -> None:
    """The cvxpy baseline on a program saved by :func:`worker_plan`."""
    from baselines import cone_problem_from_npz, solve_with_cvxpy

    rec: dict[str, Any] = {"phase": "cvxpy", "status": "running"}
    _write_json(out, rec)
    prob, blocks = cone_problem_from_npz(str(qp_path))
    res = solve_with_cvxpy(prob, blocks)
    rec.update(status="ok", phase="done", cvxpy=res.to_dict())
    _write_json(out, rec)


# -- the parent: run workers, collect, report ------------------------------------------------


def _peak_rss_of(pid: int) -> float:
    """Peak resident set size [MB] of a running process (``VmHWM``), 0 where unreadable."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return 0.0


def run_worker(kind: str, case: Case | None, timeout: float, tmp: Path,
               extra: list[str] | None = None) -> dict[str, Any]:
    """Run one worker subprocess; its record, with ``status`` ``timeout``/``crashed`` if so."""
    tag = f"{kind}-{case.name if case else 'x'}"
    out = tmp / f"{tag}.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", kind, "--out", str(out)]
    if case is not None:
        cmd += ["--case", json.dumps(asdict(case))]
    cmd += extra or []
    env = dict(os.environ, MPLBACKEND="Agg")
    err_path = tmp / f"{tag}.err"
    t0 = time.perf_counter()
    hwm = 0.0
    with err_path.open("w") as err_file:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err_file, env=env,
                                cwd=ROOT)
        code: int | None = None
        # Poll rather than wait, to read the child's peak RSS while it runs: a worker killed
        # at its time-out cannot report its own.
        while True:
            try:
                code = proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                hwm = max(hwm, _peak_rss_of(proc.pid))
                if time.perf_counter() - t0 > timeout:
                    proc.kill()
                    proc.wait()
                    break
    err = err_path.read_text()
    wall = time.perf_counter() - t0
    rec: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {}
    rec["worker_seconds"] = wall
    if code is None:
        if rec.get("status") in (None, "running"):
            rec["status"] = "timeout"
        if hwm and rec.get("peak_rss_mb") is None:
            rec["peak_rss_mb"] = hwm
            rec["peak_rss_note"] = "read from /proc while the worker ran, up to its time-out"
        rec["timeout"] = f"killed after {timeout:g} s during {rec.get('phase', 'start-up')}"
    elif code != 0 and rec.get("status") in (None, "running"):
        tail = " | ".join(err.strip().splitlines()[-3:])
        rec.update(status="crashed", error=f"exit {code}: {tail}")
    return rec


def run_mpc(timeout: float) -> dict[str, Any]:
    """Run ``bench_mpc.py`` as it stands and read its per-drone and fleet figures."""
    cmd = [sys.executable, str(HERE / "bench_mpc.py")]
    env = dict(os.environ, MPLBACKEND="Agg")
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                              cwd=ROOT, check=False)
    except subprocess.TimeoutExpired:
        return {"status": "timeout", "error": f"bench_mpc.py killed after {timeout:g} s"}
    rec: dict[str, Any] = {"command": "python benchmarks/bench_mpc.py", "exit_code":
                           proc.returncode, "wall_seconds": time.perf_counter() - t0,
                           "stdout": proc.stdout}
    drones = {}
    num = r"([-+\d.eE]+)"
    for line in proc.stdout.splitlines():
        m = re.match(rf"^\s*fleet\s+{num}\s+{num}\s+{num}", line)
        if m:
            rec["fleet"] = {"median_ms": float(m[1]), "p99_ms": float(m[2]),
                            "max_ms": float(m[3])}
            continue
        m = re.match(rf"^\s*(\S+)\s+{num}\s+{num}\s+{num}\s+(\d+)\s+{num}\s*$", line)
        if m:
            drones[m[1]] = {"median_ms": float(m[2]), "p99_ms": float(m[3]),
                            "max_ms": float(m[4]), "iterations_median": int(m[5]),
                            "max_position_error_m": float(m[6])}
        m = re.search(r"(\d+) drones x (\d+) steps", line)
        if m:
            rec["drones"], rec["steps"] = int(m[1]), int(m[2])
    rec["per_drone"] = drones
    rec["status"] = "ok" if "fleet" in rec else "unparsed"
    if proc.returncode not in (0, 1):
        rec["status"] = "crashed"
        rec["error"] = " | ".join(proc.stderr.strip().splitlines()[-3:])
    return rec


def machine_facts() -> dict[str, Any]:
    """CPU, Python, package versions, git state and load: what the numbers depend on."""
    cpu = "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions: dict[str, str | None] = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    git: dict[str, Any] = {}
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=ROOT, check=False).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"],
                               capture_output=True, text=True, cwd=ROOT,
                               check=False).stdout.split("\n")
        git = {"commit": head, "src_modified": [ln[3:] for ln in dirty if ln.strip()]}
    mem_gb = None
    with contextlib.suppress(OSError, ValueError, IndexError):
        kb = Path("/proc/meminfo").read_text().splitlines()[0].split()[1]
        mem_gb = int(kb) / 2**20
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gb": mem_gb,
            "python": platform.python_version(), "platform": platform.platform(),
            "packages": versions, "git": git, "load_average_start": list(os.getloadavg())}


def _stage_med(rec: dict[str, Any], name: str) -> float | None:
    st = rec.get("stages", {}).get(name)
    return None if st is None else float(st["median"])


def assemble(case: Case, plan: dict[str, Any], search: dict[str, Any],
             cvx: dict[str, Any] | None) -> dict[str, Any]:
    """One case's record for ``results.json``, with the ratios."""
    rec = {k: v for k, v in plan.items() if k not in ("case", "phase", "qp_file")}
    rec.update(name=case.name, family=case.family, seed=case.seed, repeat_wanted=case.repeat)
    for key in ("drones", "goals", "zones"):
        rec.setdefault(key, getattr(case, key) or None)
    rec["search"] = search.get("search")
    if search.get("status") != "ok":
        rec["search_error"] = search.get("error") or search.get("timeout") or search.get("status")
    ratios: dict[str, float] = {}
    build, solve = _stage_med(plan, "qp_build"), _stage_med(plan, "qp_solve")
    whole = plan.get("whole", {}).get("median")
    if cvx is not None:
        rec["cvxpy"] = cvx.get("cvxpy") or {"status": cvx.get("status"),
                                            "error": cvx.get("error") or cvx.get("timeout")}
        total = (cvx.get("cvxpy") or {}).get("total_seconds")
        if total is not None and build is not None and solve is not None:
            ratios["cvxpy_over_qp_build_solve"] = total / (build + solve)
        if total is not None and whole:
            ratios["cvxpy_over_whole_plan"] = total / whole
        if total is not None and plan.get("resolve"):
            ratios["cvxpy_over_resolve"] = total / plan["resolve"]["seconds"]
    if plan.get("kkt") and plan.get("resolve"):
        ratios["resolve_over_kkt"] = plan["resolve"]["seconds"] / plan["kkt"]["seconds"]
        if solve is not None:
            ratios["stage_qp_solve_over_kkt"] = solve / plan["kkt"]["seconds"]
    if rec["search"]:
        ratios["networkx_over_ours"] = rec["search"]["ratio"]
    rec["ratios"] = ratios
    return rec


def fit_exponent(x: list[float], y: list[float]) -> dict[str, Any] | None:
    """Least-squares slope of ``log y`` on ``log x`` (None with fewer than two points)."""
    pts = [(a, b) for a, b in zip(x, y, strict=True) if a and b and a > 0 and b > 0]
    if len({a for a, _ in pts}) < 2:
        return None
    lx, ly = np.log([a for a, _ in pts]), np.log([b for _, b in pts])
    slope, icpt = np.polyfit(lx, ly, 1)
    return {"exponent": float(slope), "intercept": float(icpt), "points": len(pts)}


def fits(cases: list[dict[str, Any]]) -> dict[str, Any]:
    """Exponents of whole-plan and qp_solve time vs drones and vs RSFC pairs, per family."""
    out: dict[str, Any] = {}
    for fam in sorted({c["family"] for c in cases if c["family"]}):
        ok = [c for c in cases if c["family"] == fam and c.get("status") == "ok"]
        n = [float(c["drones"]) for c in ok]
        pairs = [float(c.get("rsfc", {}).get("pairs") or 0) for c in ok]
        whole = [c["whole"]["median"] for c in ok]
        qps = [_stage_med(c, "qp_solve") or 0.0 for c in ok]
        out[fam] = {"sizes": [int(v) for v in n],
                    "whole_vs_drones": fit_exponent(n, whole),
                    "whole_vs_pairs": fit_exponent(pairs, whole),
                    "qp_solve_vs_drones": fit_exponent(n, qps),
                    "qp_solve_vs_pairs": fit_exponent(pairs, qps)}
    return out


def _by_name(cases: list[dict[str, Any]], name: str) -> dict[str, Any] | None:
    return next((c for c in cases if c["name"] == name), None)


def _unmeasured(case: dict[str, Any] | None, what: str) -> str:
    if case is None:
        return f"not run ({what} not in this run)"
    if case.get("status") != "ok":
        return f"not measurable: planner {case.get('status')} ({_short(case)})"
    return "not measured"


def _short(case: dict[str, Any], width: int = 90) -> str:
    msg = str(case.get("error") or case.get("timeout") or "")
    return msg if len(msg) <= width else msg[: width - 1] + "…"


def evaluate_targets(cases: list[dict[str, Any]], fit: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of the issue with the measured figure and met / not met / unknown."""
    out: list[dict[str, Any]] = []

    def add(key: str, measured: str, met: bool | None) -> None:
        out.append({"key": key, "target": TARGETS[key], "measured": measured, "met": met})

    def timed(key: str, case: dict[str, Any] | None, what: str, limit: float) -> None:
        if case and case.get("status") == "ok":
            w = case["whole"]
            cpu = (case.get("whole_cpu") or {}).get("median")
            add(key, f"{_fmt_s(w['median'])} (min {_fmt_s(w['min'])}, CPU {_fmt_s(cpu)})",
                w["median"] <= limit)
        else:
            add(key, _unmeasured(case, what), None if case is None else False)

    timed("paper", _by_name(cases, "paper"), "paper", 0.05)
    c64 = _by_name(cases, "open-64")
    timed("n64", c64, "64 drones", 1.0)
    c256 = _by_name(cases, "open-256")
    timed("n256_time", c256, "256 drones", 10.0)
    if c256 and c256.get("peak_rss_mb") is not None:
        gb = c256["peak_rss_mb"] / 1024
        note = "" if c256.get("status") == "ok" else f" (until the planner {c256['status']})"
        done = c256.get("status") == "ok"
        add("n256_mem", f"{gb:.2f} GB{note}", gb <= 2.0 if done else (False if gb > 2 else None))
    else:
        add("n256_mem", _unmeasured(c256, "256 drones"), None)
    r = (c64 or {}).get("ratios", {}).get("resolve_over_kkt")
    if c64 is not None and r is not None:
        ours, bound = c64["resolve"]["seconds"], c64["kkt"]["seconds"]
        add("kkt", f"{r:.0f} x ({_fmt_s(ours)} vs {_fmt_s(bound)})", r <= 10)
    else:
        add("kkt", _unmeasured(c64, "64 drones"), None)
    cvx = [(c["name"], c["ratios"]["cvxpy_over_whole_plan"]) for c in cases
           if "cvxpy_over_whole_plan" in c.get("ratios", {})]
    if cvx:
        txt = ", ".join(f"{n}: {v:.2g} x" for n, v in cvx)
        add("cvxpy", txt, all(v >= 20 for _, v in cvx))
    else:
        add("cvxpy", "cvxpy did not run or finish on any size", None)
    srch = [(c["name"], c["ratios"]["networkx_over_ours"]) for c in cases
            if "networkx_over_ours" in c.get("ratios", {})]
    if srch:
        txt = ", ".join(f"{n}: {v:.2f}" for n, v in srch) + " (networkx time / ours)"
        add("search", txt, all(v >= 1.0 for _, v in srch))
    else:
        add("search", "not measured", None)
    ex = (fit.get("open") or {}).get("whole_vs_pairs")
    exd = (fit.get("open") or {}).get("whole_vs_drones")
    if ex or exd:
        parts, pts = [], 0
        if ex:
            parts.append(f"t ∝ pairs^{ex['exponent']:.2f}")
            pts = ex["points"]
        if exd:
            parts.append(f"t ∝ drones^{exd['exponent']:.2f}")
            pts = max(pts, exd["points"])
        add("exponent", ", ".join(parts) + f" ({pts} sizes that planned)", None)
    else:
        add("exponent", "fewer than two sizes planned: no fit", None)
    return out


# -- formatting --------------------------------------------------------------------------------


def _fmt_s(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    if v < 1e-3:
        return f"{v * 1e6:.0f} µs"
    if v < 1.0:
        return f"{v * 1e3:.1f} ms" if v < 0.1 else f"{v * 1e3:.0f} ms"
    return f"{v:.2f} s" if v < 100 else f"{v:.0f} s"


def _fmt_x(v: float | None) -> str:
    return "—" if v is None else f"{v:.2g} x" if v < 10 else f"{v:.0f} x"


def _verdict(met: bool | None) -> str:
    return {True: "met", False: "NOT met", None: "—"}[met]


def _status_cell(c: dict[str, Any]) -> str:
    if c.get("status") == "ok":
        note = f", recovery: {len(c['recovery'])} rung(s) failed" if c.get("recovery") else ""
        return f"ok ({c.get('runs', 0)} runs{note})"
    if c.get("status") == "failed":
        return f"failed after {_fmt_s(c.get('failed_after_seconds'))}"
    return str(c.get("status"))


def _all_stages(cases: list[dict[str, Any]]) -> list[str]:
    names = list(dict.fromkeys(k for c in cases for k in c.get("stages", {})))
    return [n for n in names if n != "total"]


def _programs_cell(c: dict[str, Any]) -> str:
    sv = c.get("solved") or {}
    if not sv.get("programs"):
        return "—"
    dec = c.get("decomposition") or {}
    note = ", joint fallback" if dec.get("fallback_to_joint") else ""
    if dec.get("windows"):
        note += f", {dec['windows']} windows"
    return f"{sv['programs']} ({sv.get('variables', '?')}{note})"


def _rows_overview(cases: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    head = ["case", "drones/goals/zones", "status", "whole median", "whole min", "CPU median",
            "peak RSS", "joint QP vars", "joint QP rows", "programs solved (largest vars)",
            "RSFC pairs kept / all"]
    rows = []
    for c in cases:
        w = c.get("whole") or {}
        q = c.get("qp") or {}
        rs = c.get("rsfc") or {}
        pairs = f"{rs['pairs']} / {rs['all_pairs']}" if rs.get("all_pairs") else "—"
        rss = c.get("peak_rss_mb")
        rows.append([c["name"], f"{c.get('drones', '?')}/{c.get('goals', '?')}/"
                     f"{c.get('zones', '?')}", _status_cell(c), _fmt_s(w.get("median")),
                     _fmt_s(w.get("min")), _fmt_s((c.get("whole_cpu") or {}).get("median")),
                     "—" if rss is None else
                     f"{'≥ ' if c.get('peak_rss_note') else ''}{rss:.0f} MB",
                     str(q.get("variables", "—")), str(q.get("constraints", "—")),
                     _programs_cell(c), pairs])
    return head, rows


def _rows_stages(cases: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    names = _all_stages(cases)
    head = ["case", *names]
    rows = []
    for c in cases:
        st = c.get("stages", {})
        rows.append([c["name"], *(_fmt_s(st[n]["median"]) if n in st else "—" for n in names)])
    return head, rows


def _rows_qp(cases: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    head = ["case", "our qp_build+qp_solve", "our re-solve (iterations)", "cvxpy build+solve",
            "of which Clarabel", "cvxpy / our QP", "cvxpy / our plan", "KKT bound",
            "re-solve / KKT", "per iteration / KKT"]
    rows = []
    for c in cases:
        r = c.get("ratios", {})
        b, s = _stage_med(c, "qp_build"), _stage_med(c, "qp_solve")
        cv = c.get("cvxpy") or {}
        cvt = cv.get("total_seconds")
        cv_cell = _fmt_s(cvt) if cvt is not None else (
            "skipped" if not cv else str(cv.get("error") or cv.get("status")))
        rs = c.get("resolve") or {}
        rs_cell = f"{_fmt_s(rs['seconds'])} ({rs['iterations']})" if rs else "—"
        per_it = r.get("resolve_over_kkt")
        if per_it is not None and rs.get("iterations"):
            per_it /= rs["iterations"]
        else:
            per_it = None
        rows.append([
            c["name"], _fmt_s(b + s) if b is not None and s is not None else "—", rs_cell,
            cv_cell, _fmt_s(cv.get("solver_seconds")),
            _fmt_x(r.get("cvxpy_over_qp_build_solve")), _fmt_x(r.get("cvxpy_over_whole_plan")),
            _fmt_s((c.get("kkt") or {}).get("seconds")), _fmt_x(r.get("resolve_over_kkt")),
            _fmt_x(per_it),
        ])
    return head, rows


def _rows_search(cases: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    head = ["case", "roadmap nodes / edges", "queries x rounds", "ours (all queries)",
            "networkx (all queries)", "networkx / ours", "cost difference"]
    rows = []
    for c in cases:
        sr = c.get("search")
        if not sr:
            rows.append([c["name"], "—", "—", "—", "—", "—",
                         str(c.get("search_error") or "—")])
            continue
        diff = sr.get("max_cost_difference")
        rows.append([c["name"], f"{sr['nodes']} / {sr['edges']}",
                     f"{sr['queries']} x {sr.get('rounds', '?')}", _fmt_s(sr["ours_seconds"]),
                     _fmt_s(sr["networkx_seconds"]), f"{sr['ratio']:.2f}",
                     "paths differ" if diff is None else f"{diff:.1e}"])
    return head, rows


def _rich_table(title: str, head: list[str], rows: list[list[str]]) -> Any:
    from rich.table import Table

    t = Table(title=title, title_justify="left")
    for i, h in enumerate(head):
        t.add_column(h, justify="left" if i == 0 else "right", overflow="fold")
    for r in rows:
        t.add_row(*r)
    return t


def print_report(doc: dict[str, Any]) -> None:
    """The tables, on the terminal."""
    from rich.console import Console

    con = Console(width=max(160, Console().width))
    cases = doc["cases"]
    con.print(_rich_table("Whole plan (median of runs; paper includes load_scenario)",
                          *_rows_overview(cases)))
    con.print(_rich_table("Stage medians (stage_seconds)", *_rows_stages(cases)))
    con.print(_rich_table("Joint program: cvxpy and the KKT bound", *_rows_qp(cases)))
    con.print(_rich_table("A*: ours against networkx (networkx / ours > 1: ours faster)",
                          *_rows_search(cases)))
    mpc = doc.get("mpc")
    if mpc:
        fl = mpc.get("fleet")
        msg = (f"MPC (bench_mpc.py, {mpc.get('drones', '?')} drones x {mpc.get('steps', '?')} "
               f"steps): median {fl['median_ms']:.3f} ms, p99 {fl['p99_ms']:.3f} ms per drone "
               "per step") if fl else f"MPC: {mpc.get('status')} {mpc.get('error', '')}"
        con.print(msg, markup=False)
    for fam, f in doc.get("fit", {}).items():
        for key, v in f.items():
            if key != "sizes" and v:
                con.print(f"fit ({fam}) {key}: exponent {v['exponent']:.2f} "
                          f"({v['points']} sizes)", markup=False)
    con.print(_rich_table("Targets", ["target", "measured", "verdict"],
                          [[t["target"], t["measured"], _verdict(t["met"])]
                           for t in doc["targets"]]))
    for c in cases:
        if c.get("status") != "ok":
            con.print(f"{c['name']}: {c.get('status')}: {_short(c, 400)}", markup=False)
    con.print(f"wall time of the benchmark: {_fmt_s(doc['wall_seconds'])}")


def make_figure(doc: dict[str, Any], path: Path) -> None:
    """Log-log whole-plan and qp_solve time against drones and against interacting pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    colours = {"open": "C0", "swap": "C1", "ring": "C2", "dense": "C3"}
    gen = [c for c in doc["cases"] if c["family"]]
    for fam in sorted({c["family"] for c in gen}):
        col = colours.get(fam, "C4")
        ok = sorted((c for c in gen if c["family"] == fam and c.get("status") == "ok"),
                    key=lambda c: c["drones"])
        n = [c["drones"] for c in ok]
        pairs = [max(1, c.get("rsfc", {}).get("pairs") or 1) for c in ok]
        whole = [c["whole"]["median"] for c in ok]
        qps = [_stage_med(c, "qp_solve") for c in ok]
        for ax, x in ((axes[0], n), (axes[1], pairs)):
            ax.plot(x, whole, "o-", color=col, label=f"{fam}: whole plan")
            ax.plot(x, qps, "s--", color=col, alpha=0.6, label=f"{fam}: qp_solve")
        bad = [c for c in gen if c["family"] == fam and c.get("status") != "ok"]
        for c in bad:
            t = c.get("failed_after_seconds") or c.get("worker_seconds")
            mark = "x" if c.get("status") == "failed" else "^"
            axes[0].plot([c["drones"]], [t], mark, color=col, ms=10,
                         label=f"{fam}-{c['drones']}: {c.get('status')} after {_fmt_s(t)}")
    paper = _by_name(doc["cases"], "paper")
    if paper and paper.get("status") == "ok":
        axes[0].plot([paper["drones"]], [paper["whole"]["median"]], "D", color="k",
                     label="paper scenario: load + plan")
    axes[0].plot([5, 64, 256], [0.05, 1.0, 10.0], "*", color="red", ms=12,
                 label="targets (paper 50 ms, 64: 1 s, 256: 10 s)")
    fit = doc.get("fit", {}).get("open", {})
    from matplotlib.ticker import NullFormatter

    for ax, key, short, xlabel in (
        (axes[0], "whole_vs_drones", "drones", "drones"),
        (axes[1], "whole_vs_pairs", "pairs", "interacting pairs (RSFC pairs kept)"),
    ):
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_minor_formatter(NullFormatter())  # labelled minor ticks overlap
        ax.set_xlabel(xlabel)
        ax.set_ylabel("time [s]")
        ax.grid(True, which="both", alpha=0.3)
        f = fit.get(key)
        if f:
            ax.set_title(f"open: whole plan ∝ {short}^{f['exponent']:.2f} "
                         f"({f['points']} sizes)")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"swarmsync planning time, {doc['machine']['cpu']}, "
                 f"{doc['machine']['cores']} cores", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _summary_lines(doc: dict[str, Any]) -> list[str]:
    """A few sentences computed from the figures: what is met, and where the time goes."""
    cases = doc["cases"]
    tg = doc["targets"]
    judged = [t for t in tg if t["met"] is not None]
    unjudged = [t for t in tg if t["met"] is None and t["key"] != "exponent"]
    out = [f"- {sum(bool(t['met']) for t in judged)} of {len(judged)} judged targets are met; "
           f"{len(unjudged)} could not be judged in this run; the exponent is reported without "
           "a threshold."]
    bad = [c["name"] for c in cases if c.get("status") != "ok"]
    if bad:
        out.append(f"- No verified plan at {', '.join(bad)} (see Failures): the time targets "
                   "there are not met, and the exponents below rest on the sizes that planned.")
    ok = [c for c in cases if c.get("status") == "ok" and c.get("resolve") and c.get("kkt")]
    if ok:
        big = max(ok, key=lambda c: c["qp"]["variables"])
        st = big.get("stages", {})
        tot = sum(v["median"] for k, v in st.items() if k != "total")
        solver = sum(st[k]["median"] for k in ("initial", "qp_solve") if k in st)
        it = big["resolve"]["iterations"]
        per = big["ratios"]["resolve_over_kkt"] / max(it, 1)
        if tot > 0:
            out.append(
                f"- At {big['name']} the Clarabel stages (`initial`, `qp_solve`) are "
                f"{100 * solver / tot:.0f} % of the stage time.  A solve of the joint program "
                f"(which the decomposed planner avoids unless a group fails) takes {it} "
                f"interior-point iterations at {per:.1f} x the KKT bound each: the "
                f"{big['ratios']['resolve_over_kkt']:.0f} x gap to the bound is mostly the "
                "iteration count, not the cost of one iteration.")
    c64 = _by_name(cases, "open-64")
    staged = (c64 or {}).get("ratios", {}).get("stage_qp_solve_over_kkt")
    if c64 is not None and staged is not None:
        dec = c64.get("decomposition") or {}
        out.append(
            f"- The planner's own `qp_solve` stage at open-64 (the decomposed programs: "
            f"{dec.get('programs', '?')} windows of groups of up to "
            f"{max(dec.get('groups') or [0])} drones) takes {staged:.1f} x the joint "
            "program's KKT bound.  It gives a verified solution of the same constraints, not "
            "the joint program's optimum, so the target is judged on the solve of the whole "
            "program.")
    cv = [c for c in cases if (c.get("cvxpy") or {}).get("total_seconds")]
    if cv:
        frac = [c["cvxpy"]["solver_seconds"] / c["cvxpy"]["total_seconds"] for c in cv
                if c["cvxpy"].get("solver_seconds")]
        if frac:
            out.append(
                f"- Clarabel is {100 * min(frac):.0f}-{100 * max(frac):.0f} % of cvxpy's time "
                "on the same program, so cvxpy's modelling overhead is small: being 20 x "
                "faster than cvxpy means planning in 1/20 of one Clarabel solve of the joint "
                "program, which a faster assembly alone cannot give.")
    sr = [c["ratios"]["networkx_over_ours"] for c in cases
          if "networkx_over_ours" in c.get("ratios", {})]
    if sr:
        verdict = "faster" if min(sr) >= 1 else "slower"
        out.append(f"- Our A* is {verdict} than networkx: networkx time / ours "
                   f"{min(sr):.2f}-{max(sr):.2f} (same paths, same costs).")
    return out


def _rel(path: Path) -> str:
    """``path`` relative to the repository root where it lies inside it."""
    p = path.resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(lines)


#: The heading of ``BENCHMARKS.md`` from which it is written by hand (figures measured by
#: hand, with their commands): :func:`write_markdown` keeps it and everything after it.
HAND_SECTION = "## Reliability, normal strategies and tracking (measured by hand, same machine)"


def hand_section(path: Path) -> str:
    """The part of the report at ``path`` written by hand (from :data:`HAND_SECTION` to the
    end), or ``""`` when there is none."""
    if not path.exists():
        return ""
    text = path.read_text(encoding="utf-8")
    at = text.find(f"\n{HAND_SECTION}\n")
    return "" if at < 0 else text[at + 1 :]


def write_markdown(doc: dict[str, Any], path: Path, figure: Path) -> None:
    """``BENCHMARKS.md``: the figures, the command, the machine and the targets; the part
    written by hand (:func:`hand_section`) is kept after them."""
    kept = hand_section(path)
    m = doc["machine"]
    cases = doc["cases"]
    pk = m["packages"]
    git = m.get("git") or {}
    dirty = git.get("src_modified") or []
    base = [c["rss_start_mb"] for c in cases if c.get("rss_start_mb")]
    base_txt = f"about {np.median(base):.0f} MB" if base else "included"
    lines = [
        "# Benchmarks",
        "",
        "Produced by `make bench`, i.e.",
        "",
        "```",
        doc["command"],
        "```",
        "",
        f"run on {doc['started']} in {_fmt_s(doc['wall_seconds'])} of wall time; the raw "
        f"figures are in `{_rel(Path(doc['results_file']))}`.  Rerun fast with "
        "`.venv/bin/python benchmarks/run.py --quick` (paper, 5 and 16 drones, 3 repeats).",
        "",
        "## Machine",
        "",
        _md_table(["fact", "value"], [
            ["CPU", f"{m['cpu']}, {m['cores']} cores"
             + (f", {m['memory_gb']:.1f} GB RAM" if m.get("memory_gb") else "")],
            ["Python", m["python"]],
            ["packages", ", ".join(f"{k} {v}" for k, v in pk.items() if v)],
            ["code", f"git {git.get('commit', '?')}"
             + (f" with uncommitted changes in {', '.join(dirty)}" if dirty else "")],
            ["load average (1, 5, 15 min) at start / end",
             " / ".join(", ".join(f"{v:.1f}" for v in la)
                        for la in (m["load_average_start"], doc["load_average_end"]))],
        ]),
        "",
        "The machine is shared (other jobs ran during the benchmark when the load average "
        "is above ~1): differences below ~20 % are noise.  All times are wall-clock medians.",
        "",
        "## Targets",
        "",
        _md_table(["target", "measured", "verdict"],
                  [[t["target"], t["measured"], _verdict(t["met"])] for t in doc["targets"]]),
        "",
        *_summary_lines(doc),
        "",
        "## Whole plan",
        "",
        "Paper: `load_scenario` of the packaged file plus `plan_detailed`.  Generated "
        "(`generate_scenario(family, drones=, goals=, zones=, seed=0)`): `plan_detailed` "
        "alone.  Every size ran in its own subprocess (time-out "
        f"{doc['config']['timeout']:g} s); peak RSS is that process's `ru_maxrss` (imports "
        f"and scenario {base_txt}).  *CPU* is the process time of the same runs: less "
        "sensitive than wall time to other jobs on the machine.",
        "",
        _md_table(*_rows_overview(cases)),
        "",
        "## Stages (medians)",
        "",
        _md_table(*_rows_stages(cases)),
        "",
        "## Baselines on the same problems",
        "",
        "- **cvxpy**: the final joint program (`PlanResult.joint_program()`, "
        "which the decomposed planner itself does not solve) declared in cvxpy, one "
        "variable per drone, `0.5 * quad_form(x, P)`, the equality and inequality rows as "
        "sparse-matrix constraints and one vectorised `cp.SOC` for the limit cones, solved by "
        "Clarabel through cvxpy with the planner's tolerances; time is building the "
        "`cp.Problem` plus `solve()`.  Run in its own subprocess with a time-out of "
        f"{doc['config']['cvxpy_timeout']:g} s, up to "
        f"{doc['config']['cvxpy_max_drones']} drones.",
        "- **KKT bound**: `scipy.sparse.linalg.splu` factorisation and solve of "
        "`[[P + 1e-9 I, A_eq'], [A_eq, -1e-9 I]]` (the equality-constrained part only): "
        "a lower bound for one interior-point iteration, hence for any solver.  Compared with "
        "a fresh Clarabel solve of the same final program (*re-solve*; the stage time "
        "`qp_solve` may sum several solves when the recovery ladder ran).",
        "- **A\\***: `networkx.astar_path` against `swarmsync.search.astar` on the full "
        "roadmap with `edge_costs` weights and the Euclidean heuristic, on every "
        "start-to-goal query (200 drawn at random when there are more); graph construction "
        "is not timed; both return paths of equal cost.",
        "",
        _md_table(*_rows_qp(cases)),
        "",
        "*per iteration / KKT*: the re-solve divided by its interior-point iterations, against "
        "the bound; an iteration factors the full KKT system (with the inequality and cone "
        "rows), so a few times the bound is what one iteration costs at best.",
        "",
        "A\\* (*networkx / ours* above 1 means ours is faster):",
        "",
        _md_table(*_rows_search(cases)),
        "",
    ]
    mpc = doc.get("mpc")
    if mpc:
        lines += ["## MPC tracking (`benchmarks/bench_mpc.py`)", ""]
        if mpc.get("fleet"):
            fl = mpc["fleet"]
            rows = [[d, f"{v['median_ms']:.3f}", f"{v['p99_ms']:.3f}", f"{v['max_ms']:.3f}"]
                    for d, v in mpc["per_drone"].items()]
            rows.append(["fleet", f"{fl['median_ms']:.3f}", f"{fl['p99_ms']:.3f}",
                         f"{fl['max_ms']:.3f}"])
            lines += [f"Per drone per step, {mpc.get('drones', '?')} drones x "
                      f"{mpc.get('steps', '?')} steps on the paper plan (its own targets: "
                      "median <= 1 ms, p99 <= 3 ms).", "",
                      _md_table(["drone", "median ms", "p99 ms", "max ms"], rows), ""]
        else:
            lines += [f"bench_mpc.py: {mpc.get('status')}: {mpc.get('error', '')}", ""]
    lines += ["## Scaling", "", f"![scaling]({_rel(figure)})", ""]
    fit_rows = []
    for fam, f in doc.get("fit", {}).items():
        for key in ("whole_vs_drones", "whole_vs_pairs", "qp_solve_vs_drones",
                    "qp_solve_vs_pairs"):
            v = f.get(key)
            fit_rows.append([fam, key.replace("_", " "),
                             "—" if not v else f"{v['exponent']:.2f}",
                             "—" if not v else str(v["points"])])
    lines += ["Least-squares slope of log(time) on log(drones) and on log(RSFC pairs kept), "
              "over the sizes that planned (failed and timed-out sizes are left out of the fit "
              "and marked in the figure at the time they took).", "",
              _md_table(["family", "fit", "exponent", "sizes"], fit_rows), ""]
    share = []
    for c in cases:
        st = c.get("stages", {})
        tot = sum(v["median"] for k, v in st.items() if k != "total")
        solver = sum(st[k]["median"] for k in ("initial", "qp_solve") if k in st)
        if tot > 0:
            share.append(f"{c['name']} {100 * solver / tot:.0f} %")
    if share:
        lines += ["Where the time goes: the two Clarabel stages (`initial` and `qp_solve`) take "
                  + ", ".join(share) + " of the stage time (medians).", ""]
    bad = [c for c in cases if c.get("status") != "ok"]
    if bad:
        lines += ["## Failures", ""]
        lines += [f"- **{c['name']}** ({c.get('status')}): {_short(c, 600)}" for c in bad]
        lines.append("")
    if kept:
        lines.append(kept.rstrip("\n") + "\n")
    path.write_text("\n".join(lines), encoding="utf-8")


# -- entry point -------------------------------------------------------------------------------


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options (``--worker`` is internal: one measurement in a subprocess)."""
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--quick", action="store_true",
                   help="paper + 5 and 16 drones, 3 repeats, cvxpy up to 16 drones")
    p.add_argument("--sizes", type=str, default=None, help="drone counts, e.g. 5,16,64,256")
    p.add_argument("--families", type=str, default="open", help="generator families, e.g. "
                   "open,swap")
    p.add_argument("--repeat", type=int, default=None, help="timed runs per case (default: "
                   f"paper {PAPER_REPEATS}, then {REPEATS})")
    p.add_argument("--timeout", type=float, default=300.0, help="per-size time-out [s]")
    p.add_argument("--budget", type=float, default=120.0,
                   help="no further repeat starts once a size has used this much [s]")
    p.add_argument("--cvxpy-timeout", type=float, default=180.0)
    p.add_argument("--cvxpy-max-drones", type=int, default=None,
                   help="largest size given to cvxpy (default 64, 16 with --quick)")
    p.add_argument("--no-cvxpy", action="store_true")
    p.add_argument("--no-mpc", action="store_true")
    rep = p.add_mutually_exclusive_group()
    rep.add_argument("--report", dest="report", action="store_true", default=None,
                     help="write BENCHMARKS.md and docs/scaling.png (default: full runs only)")
    rep.add_argument("--no-report", dest="report", action="store_false")
    p.add_argument("--out", type=Path, default=None, help="results JSON path")
    p.add_argument("--worker", choices=["plan", "search", "cvxpy"], help=argparse.SUPPRESS)
    p.add_argument("--case", type=str, default=None, help=argparse.SUPPRESS)
    p.add_argument("--qp", type=Path, default=None, help=argparse.SUPPRESS)
    return p.parse_args(argv)


def _worker_main(args: argparse.Namespace) -> int:
    out: Path = args.out
    if args.worker == "cvxpy":
        worker_cvxpy(args.qp, out)
        return 0
    case = Case(**json.loads(args.case))
    if args.worker == "search":
        worker_search(case, out)
    else:
        worker_plan(case, out, args.qp, args.budget)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit status 0 (targets are reported, not enforced)."""
    args = parse_args(argv)
    if args.worker:
        return _worker_main(args)
    from rich.console import Console

    con = Console()
    sizes = [int(s) for s in args.sizes.split(",")] if args.sizes else (
        [5, 16] if args.quick else sorted(SIZES))
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    repeat = args.repeat or (QUICK_REPEATS if args.quick else None)
    cvx_max = args.cvxpy_max_drones or (16 if args.quick else 64)
    full = not args.quick and args.sizes is None and args.repeat is None
    report = full if args.report is None else args.report
    out = args.out or (RESULTS_QUICK if args.quick else RESULTS)
    cases = build_cases(sizes, families, repeat)
    cvxpy_ok = not args.no_cvxpy
    if cvxpy_ok:
        try:
            import cvxpy  # noqa: F401  (only to learn whether the baseline can run)
        except ImportError:
            con.print("cvxpy is not installed: `.venv/bin/pip install cvxpy` for that baseline")
            cvxpy_ok = False
    doc: dict[str, Any] = {
        "format": FORMAT,
        "command": " ".join([".venv/bin/python", "benchmarks/run.py", *(argv or sys.argv[1:])]),
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": machine_facts(),
        "config": {"sizes": sizes, "families": families, "repeat": repeat,
                   "timeout": args.timeout, "budget": args.budget,
                   "cvxpy_timeout": args.cvxpy_timeout, "cvxpy_max_drones": cvx_max,
                   "cvxpy": cvxpy_ok, "quick": args.quick},
        "results_file": str(out.resolve()),
        "cases": [],
    }
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="swarmsync-bench-") as tmp_s:
        tmp = Path(tmp_s)
        for case in cases:
            con.print(f"[bold]{case.name}[/bold]: search baseline …")
            search = run_worker("search", case, args.timeout, tmp)
            con.print(f"[bold]{case.name}[/bold]: planner, up to {case.repeat} runs …")
            qp_file = tmp / f"{case.name}.npz"
            plan = run_worker("plan", case, args.timeout, tmp,
                              ["--qp", str(qp_file), "--budget", str(args.budget)])
            cvx = None
            n = plan.get("drones", case.drones)
            if cvxpy_ok and plan.get("qp_file") and n <= cvx_max:
                con.print(f"[bold]{case.name}[/bold]: cvxpy baseline …")
                cvx = run_worker("cvxpy", None, args.cvxpy_timeout, tmp,
                                 ["--qp", str(qp_file)])
            rec = assemble(case, plan, search, cvx)
            con.print(f"  {_status_cell(rec)}; whole median "
                      f"{_fmt_s((rec.get('whole') or {}).get('median'))}"
                      + (f"; {_short(rec)}" if rec.get("status") != "ok" else ""), markup=False)
            doc["cases"].append(rec)
            doc["wall_seconds"] = time.perf_counter() - t_start
            _write_json(out, doc)  # partial results survive an interrupted run
    if not args.no_mpc:
        con.print("[bold]MPC[/bold]: benchmarks/bench_mpc.py …")
        doc["mpc"] = run_mpc(args.timeout)
    doc["fit"] = fits(doc["cases"])
    doc["targets"] = evaluate_targets(doc["cases"], doc["fit"])
    doc["load_average_end"] = list(os.getloadavg())
    doc["wall_seconds"] = time.perf_counter() - t_start
    _write_json(out, doc)
    if report:
        make_figure(doc, FIGURE)
        write_markdown(doc, REPORT, FIGURE)
    print_report(doc)
    con.print(f"results: {out}" + (f"; report: {REPORT}, figure: {FIGURE}" if report else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())

