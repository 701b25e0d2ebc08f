"""Many scenarios at once: plan, verify (and simulate) each as a pure task on any executor.

A :class:`BatchTask` names one scenario, either a file or a generator spec (family, counts,
seed), and is small and picklable so it can be shipped to a worker process or another machine.
:func:`run_task` turns it into a :class:`BatchResult` and never raises: a scenario that cannot be
loaded or planned is a result with ``success=False``, the pipeline ``stage`` that failed and
the error's message as ``reason``.  :func:`run_batch` maps tasks over any
:class:`concurrent.futures.Executor`; :func:`make_executor` builds one from a spec string:

``local``
    A :class:`~concurrent.futures.ProcessPoolExecutor` on this machine (the default).
``dask``
    A local Dask cluster (``distributed.LocalCluster``), one single-threaded worker process
    per worker.
``dask://HOST:PORT``
    The Dask scheduler at ``tcp://HOST:PORT``.
``ray``, ``ray://ADDR``
    A local Ray instance, or the Ray cluster at ``ray://ADDR`` (Ray Client).

Results do not depend on the executor: the same tasks give the same table, order aside, save
for the timing columns (:data:`TIMING_COLUMNS`).  :func:`write_results_csv` sorts the rows by
(scenario, seed) so files written through different executors can be compared line by line.

Workers of a remote cluster need swarmsync installed and, for file tasks, the scenario file at
the same path (a shared file system); generator tasks carry everything they need.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import multiprocessing
import os
import re
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, ParamSpec, TypeVar

import numpy as np

from swarmsync._files import write_atomically
from swarmsync.errors import (
    InfeasiblePlanError,
    NoPathError,
    PlanFileError,
    ScenarioError,
    SwarmsyncError,
    VerificationError,
)
from swarmsync.pipeline import STAGES, PlannerOptions
from swarmsync.scenario import MAX_DRONES, MAX_GOALS, MAX_ZONES, Scenario
from swarmsync.tracking import MpcOptions

__all__ = [
    "DEFAULT_COUNTS",
    "RESULT_COLUMNS",
    "SIMULATION_COLUMNS",
    "STAGES",
    "TIMING_COLUMNS",
    "BatchProgress",
    "BatchResult",
    "BatchSpecError",
    "BatchSummary",
    "BatchTask",
    "ExecutorSpec",
    "GeneratorSpec",
    "file_tasks",
    "generator_tasks",
    "make_executor",
    "parse_executor_spec",
    "parse_generator_spec",
    "run_batch",
    "run_task",
    "sort_results",
    "summarise",
    "write_results_csv",
]

"""The pipeline stages whose wall time :func:`~swarmsync.pipeline.plan_detailed` records."""

RESULT_COLUMNS = (
    "scenario", "source", "family", "seed", "drones", "goals", "zones", "success", "stage",
    "reason", "arrival_time", "min_separation_ratio", "min_clearance", "plan_seconds",
    *(f"{s}_seconds" for s in STAGES),
)
"""Columns of every results table, in order."""

SIMULATION_COLUMNS = ("arrival_spread", "max_position_error", "simulate_seconds")
"""Columns added when the batch simulates (``BatchTask.simulate``)."""

TIMING_COLUMNS = ("plan_seconds", *(f"{s}_seconds" for s in STAGES), "simulate_seconds")
"""Columns that measure wall time: the only ones that differ between two runs of one batch."""

DEFAULT_COUNTS = (5, 3, 14)
"""Drones, goals and zones of a generator spec that gives only the family and the count."""

_EXECUTORS = "local, dask, dask://HOST:PORT, ray or ray://ADDR"
_DASK_CONNECT_TIMEOUT = 10.0  # [s] before an unreachable Dask scheduler is reported

_P = ParamSpec("_P")
_T = TypeVar("_T")


class BatchSpecError(ScenarioError):
    """An argument of a batch run is invalid.

    A malformed generator or executor spec, an executor whose package is not installed, or a
    cluster that cannot be reached.  It describes input, so it is a
    :class:`~swarmsync.errors.ScenarioError` (the command line exits with code 2); ``source``
    names the argument (``"--executor"``, ``"--generate"``).
    """


# -- tasks and results ---------------------------------------------------------------------------


@dataclass(frozen=True)
class GeneratorSpec:
    """Arguments of :func:`~swarmsync.generate.generate_scenario` for one scenario.

    Attributes
    ----------
    family:
        One of :data:`~swarmsync.generate.FAMILIES`.
    drones, goals, zones:
        Counts of drones, goals and keep-out zones.
    seed:
        The generator's seed.
    """

    family: str
    drones: int
    goals: int
    zones: int
    seed: int

    @property
    def name(self) -> str:
        """The generated scenario's name, ``{family}-{drones}d{goals}g{zones}z-s{seed}``."""
        return f"{self.family}-{self.drones}d{self.goals}g{self.zones}z-s{self.seed}"


@dataclass(frozen=True)
class BatchTask:
    """One scenario to plan and verify (and optionally simulate) on a worker.

    Attributes
    ----------
    source:
        A scenario file path (YAML or JSON), or a :class:`GeneratorSpec`.
    simulate:
        Also track the plan with MPC on the triple-integrator plant (disturbances on, seed 0)
        and report the arrival spread and the tracking error.
    planner:
        Planner settings; ``None`` for the defaults.
    mpc:
        Tracking settings (with ``simulate``); ``None`` for the defaults.
    """

    source: str | GeneratorSpec
    simulate: bool = False
    planner: PlannerOptions | None = None
    mpc: MpcOptions | None = None

    @property
    def label(self) -> str:
        """The name the task goes by before its scenario is loaded (file stem or spec name)."""
        if isinstance(self.source, GeneratorSpec):
            return self.source.name
        return Path(self.source).stem


@dataclass(frozen=True)
class BatchResult:
    """The outcome of one :class:`BatchTask`: one row of the results table.

    Attributes
    ----------
    scenario:
        Scenario name (``name`` in the file, else the file stem; the generated name).
    source:
        The scenario file as the task gave it; ``None`` for a generated scenario.  Two files
        may hold scenarios of one name (``a/s.yaml`` and ``b/s.yaml``): this tells their
        rows apart.
    family, seed:
        Generator family and seed; ``None`` for a scenario file.
    drones, goals, zones:
        Counts; ``None`` when a scenario file could not be loaded.
    success:
        True when a verified plan was found (and, with ``simulate``, tracked).
    stage:
        Where it failed: ``"input"`` (loading or generating), ``"search"`` (no path), the
        planner stage that failed (``"assignment"``, ``"initial"``, ``"joint_qp"``,
        ``"verify"``...), ``"plan"`` (an unexpected error while planning), ``"simulate"``, or
        ``"worker"`` (the worker running it died); ``""`` on success.
    reason:
        The error message on one line (``"internal error: ..."`` for a bug); ``""`` on success.
    arrival_time:
        Common arrival time of the plan [s].
    min_separation_ratio:
        Least ``|p_i - p_j| / (r_i + r_j)`` over the planned flight (>= 1 is safe; ``inf``
        for one drone).
    min_clearance:
        Least distance [m] of a planned drone disc from a keep-out zone (>= 0 is clear;
        ``inf`` without zones).
    plan_seconds:
        Wall time [s] of the planning call, verification included, whether it failed or not.
    stage_seconds:
        Wall time [s] of each pipeline stage (keys from :data:`STAGES`); successful plans only.
    simulated:
        Whether the task asked for a simulation (its columns are in the table).
    arrival_spread:
        ``max - min`` of the tracked arrival times [s]; ``None`` if a drone never arrived.
    max_position_error:
        Largest distance [m] of a tracked drone from its planned position.
    simulate_seconds:
        Wall time [s] of the simulation.
    """

    scenario: str
    source: str | None = None
    family: str | None = None
    seed: int | None = None
    drones: int | None = None
    goals: int | None = None
    zones: int | None = None
    success: bool = False
    stage: str = ""
    reason: str = ""
    arrival_time: float | None = None
    min_separation_ratio: float | None = None
    min_clearance: float | None = None
    plan_seconds: float | None = None
    stage_seconds: dict[str, float] = field(default_factory=dict)
    simulated: bool = False
    arrival_spread: float | None = None
    max_position_error: float | None = None
    simulate_seconds: float | None = None

    def row(self) -> dict[str, Any]:
        """The result as one table row: :data:`RESULT_COLUMNS` (and, if simulated,
        :data:`SIMULATION_COLUMNS`) mapped to values, ``None`` where unknown."""
        out: dict[str, Any] = {
            "scenario": self.scenario, "source": self.source, "family": self.family,
            "seed": self.seed, "drones": self.drones, "goals": self.goals, "zones": self.zones,
            "success": self.success, "stage": self.stage, "reason": self.reason,
            "arrival_time": self.arrival_time,
            "min_separation_ratio": self.min_separation_ratio,
            "min_clearance": self.min_clearance, "plan_seconds": self.plan_seconds,
        }
        for s in STAGES:
            out[f"{s}_seconds"] = self.stage_seconds.get(s)
        if self.simulated:
            out["arrival_spread"] = self.arrival_spread
            out["max_position_error"] = self.max_position_error
            out["simulate_seconds"] = self.simulate_seconds
        return out


BatchProgress = Callable[[int, int, BatchResult], None]
"""``progress(done, total, result)``, called in the submitting process as each task ends."""


def file_tasks(paths: Iterable[str | os.PathLike[str]], *, simulate: bool = False,
               planner: PlannerOptions | None = None,
               mpc: MpcOptions | None = None) -> list[BatchTask]:
    """One task per scenario file, in the order given.

    Paths are kept as given; a relative path is read relative to the worker's working
    directory (the same as the caller's for the local executors).
    """
    return [BatchTask(os.fspath(p), simulate, planner, mpc) for p in paths]


def parse_generator_spec(text: str) -> list[GeneratorSpec]:
    """Parse ``family:N[:drones:goals:zones]``: ``N`` scenarios of seeds ``0 .. N-1``.

    Drones, goals and zones default to :data:`DEFAULT_COUNTS` (5, 3, 14, the paper's sizes).

    Raises
    ------
    BatchSpecError
        For an unknown family, a count that is not a whole number, or one out of range.
    """
    from swarmsync.generate import FAMILIES

    parts = text.strip().split(":")
    fix = "write family:N or family:N:drones:goals:zones, e.g. open:20:5:3:14"
    if len(parts) not in (2, 5):
        raise BatchSpecError(f"{text!r} is not a generator spec; {fix}", source="--generate")
    family = parts[0].strip()
    if family not in FAMILIES:
        raise BatchSpecError(f"unknown family {family!r} in {text!r}; choose one of "
                             f"{', '.join(FAMILIES)}", source="--generate")
    try:
        numbers = [int(p) for p in parts[1:]]
    except ValueError:
        raise BatchSpecError(f"{text!r} has a count that is not a whole number; {fix}",
                             source="--generate") from None
    count, (drones, goals, zones) = numbers[0], (numbers[1:] or DEFAULT_COUNTS)
    for what, n, lo, hi in (("N", count, 1, 1_000_000), ("drones", drones, 1, MAX_DRONES),
                            ("goals", goals, 1, MAX_GOALS), ("zones", zones, 0, MAX_ZONES)):
        if not lo <= n <= hi:
            raise BatchSpecError(f"{what} = {n} in {text!r} is out of range; use {lo} to {hi}",
                                 source="--generate")
    return [GeneratorSpec(family, drones, goals, zones, seed) for seed in range(count)]


def generator_tasks(text: str, *, simulate: bool = False, planner: PlannerOptions | None = None,
                    mpc: MpcOptions | None = None) -> list[BatchTask]:
    """The tasks of a generator spec ``family:N[:drones:goals:zones]`` (seeds ``0 .. N-1``).

    Raises
    ------
    BatchSpecError
        For a malformed spec (see :func:`parse_generator_spec`).
    """
    return [BatchTask(s, simulate, planner, mpc) for s in parse_generator_spec(text)]


# -- the task ------------------------------------------------------------------------------------


def _one_line(message: str) -> str:
    return "; ".join(line.strip() for line in message.splitlines() if line.strip())


def _failure_stage(error: SwarmsyncError, phase: str) -> str:
    """The pipeline stage an error belongs to (``phase`` when the error does not say)."""
    if isinstance(error, ScenarioError | PlanFileError):
        return "input"
    if isinstance(error, NoPathError):
        return "search"
    if isinstance(error, InfeasiblePlanError):
        return error.stage
    if isinstance(error, VerificationError):
        return "verify"
    return phase


def _known_fields(task: BatchTask) -> dict[str, Any]:
    """The fields of a result that are known before the task runs."""
    known: dict[str, Any] = {"scenario": task.label, "simulated": task.simulate}
    if isinstance(task.source, GeneratorSpec):
        s = task.source
        known.update(family=s.family, seed=s.seed, drones=s.drones, goals=s.goals,
                     zones=s.zones)
    else:
        known["source"] = os.fspath(task.source)
    return known


def run_task(task: BatchTask) -> BatchResult:
    """Load or generate the task's scenario, plan and verify it, and simulate it if asked.

    A pure function of the task (the timing fields aside), safe to run in any process.

    Parameters
    ----------
    task:
        The scenario and what to do with it.

    Returns
    -------
    BatchResult
        Never raises: a :class:`~swarmsync.errors.SwarmsyncError` becomes a result with
        ``success=False``, its stage and its message as ``reason``; any other exception
        becomes ``reason="internal error: <type>: <message>"`` at the phase it happened in
        (``"input"``, ``"plan"`` or ``"simulate"``).
    """
    out = _known_fields(task)
    phase = "input"
    try:
        sc = _load(task)
        out.update(scenario=sc.name, drones=len(sc.drones), goals=len(sc.goals),
                   zones=len(sc.zones))
        phase = "plan"
        from swarmsync.pipeline import plan_detailed

        t0 = time.perf_counter()
        try:
            result = plan_detailed(sc, task.planner)
        finally:
            out["plan_seconds"] = time.perf_counter() - t0
        report = result.report
        stage_seconds = result.plan.stats.get("stage_seconds", {})
        out.update(
            arrival_time=float(result.plan.arrival_time),
            min_separation_ratio=float(report.min_separation_ratio),
            min_clearance=float(np.min(report.min_clearance))
            if len(report.min_clearance) else math.inf,
            stage_seconds={s: float(stage_seconds[s]) for s in STAGES if s in stage_seconds},
        )
        if task.simulate:
            phase = "simulate"
            from swarmsync.tracking import simulate

            t0 = time.perf_counter()
            track = simulate(sc, result.plan, options=task.mpc)
            out.update(
                arrival_spread=track.arrival_spread,
                max_position_error=max(d.max_position_error for d in track.drones),
                simulate_seconds=time.perf_counter() - t0,
            )
    except SwarmsyncError as e:
        out.update(stage=_failure_stage(e, phase), reason=_one_line(str(e)))
    except ValueError as e:
        # The generator reports bad arguments as ValueError: input, not a bug.
        prefix = "" if phase == "input" else f"internal error: {type(e).__name__}: "
        out.update(stage=phase, reason=prefix + _one_line(str(e)))
    except Exception as e:  # a batch reports every failure as a row, never as a crash
        out.update(stage=phase, reason=_internal(e))
    else:
        out["success"] = True
    return BatchResult(**out)


def _internal(error: BaseException) -> str:
    return f"internal error: {type(error).__name__}: {_one_line(str(error)) or repr(error)}"


def _load(task: BatchTask) -> Scenario:
    if isinstance(task.source, GeneratorSpec):
        from swarmsync.generate import generate_scenario

        s = task.source
        return generate_scenario(s.family, drones=s.drones, goals=s.goals, zones=s.zones,
                                 seed=s.seed)
    from swarmsync.scenario import load_scenario

    return load_scenario(task.source)


# -- the batch -----------------------------------------------------------------------------------


def run_batch(
    tasks: Iterable[BatchTask],
    executor: Executor | None = None,
    progress: BatchProgress | None = None,
    *,
    workers: int | None = None,
) -> list[BatchResult]:
    """Run every task on ``executor`` and collect the results as they complete.

    Parameters
    ----------
    tasks:
        The tasks, e.g. from :func:`file_tasks` and :func:`generator_tasks`.
    executor:
        Any :class:`concurrent.futures.Executor` (see :func:`make_executor`); by default a
        local process pool of ``workers`` processes, created and shut down here.
    progress:
        Called as ``progress(done, total, result)`` after each task completes.
    workers:
        Size of the default pool (default ``os.cpu_count()``, at most one per task); ignored
        when ``executor`` is given.

    Returns
    -------
    list of BatchResult
        One per task, in the order of ``tasks``.  A task whose worker died (the executor's
        future raised) gives a result with ``stage="worker"``; the batch itself goes on.
    """
    todo = list(tasks)
    if not todo:
        return []
    if executor is None:
        n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
        with make_executor("local", n) as pool:
            return run_batch(todo, pool, progress)
    futures = {executor.submit(run_task, t): k for k, t in enumerate(todo)}
    results: list[BatchResult | None] = [None] * len(todo)
    for done, fut in enumerate(as_completed(futures), start=1):
        k = futures[fut]
        res = _collect(fut, todo[k])
        results[k] = res
        if progress is not None:
            progress(done, len(todo), res)
    return [r for r in results if r is not None]


def _collect(fut: Future[BatchResult], task: BatchTask) -> BatchResult:
    try:
        return fut.result()
    except Exception as e:  # the task never raises: this is the worker or the transport
        return BatchResult(**_known_fields(task), stage="worker",
                           reason=f"worker failed: {_internal(e)}")


# -- executors -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExecutorSpec:
    """A parsed executor spec (see :func:`parse_executor_spec`).

    Attributes
    ----------
    kind:
        ``"local"``, ``"dask"`` or ``"ray"``.
    address:
        ``tcp://HOST:PORT`` of a Dask scheduler or ``ray://ADDR`` of a Ray cluster; ``None``
        to start a local one.
    """

    kind: Literal["local", "dask", "ray"]
    address: str | None = None


def parse_executor_spec(spec: str) -> ExecutorSpec:
    """Parse ``local``, ``dask``, ``dask://HOST:PORT``, ``ray`` or ``ray://ADDR``.

    Raises
    ------
    BatchSpecError
        For anything else, or a Dask address without a numeric port.
    """
    text = spec.strip()
    if text in ("local", "dask", "ray"):
        return ExecutorSpec(text)  # type: ignore[arg-type]  # narrowed by the test above
    if text.startswith("dask://"):
        host, sep, port = text.removeprefix("dask://").rpartition(":")
        if not (host and sep and port.isdigit() and 0 < int(port) < 65536):
            raise BatchSpecError(f"{spec!r} is not dask://HOST:PORT (e.g. dask://10.0.0.5:8786)",
                                 source="--executor")
        return ExecutorSpec("dask", f"tcp://{host}:{port}")
    if text.startswith("ray://") and len(text) > len("ray://"):
        return ExecutorSpec("ray", text)
    raise BatchSpecError(f"unknown executor {spec!r}; use {_EXECUTORS}", source="--executor")


@contextmanager
def make_executor(spec: str | ExecutorSpec, workers: int | None = None) -> Iterator[Executor]:
    """A context manager yielding the executor ``spec`` names; it is shut down on exit.

    Parameters
    ----------
    spec:
        ``local`` (a process pool), ``dask`` (a local Dask cluster), ``dask://HOST:PORT``
        (a running Dask scheduler), ``ray`` (a local Ray instance) or ``ray://ADDR`` (a Ray
        cluster through Ray Client); or a parsed :class:`ExecutorSpec`.
    workers:
        Worker processes of a local executor (default ``os.cpu_count()``); a cluster given by
        address has its own workers and ignores it.

    Raises
    ------
    BatchSpecError
        For a malformed spec, when ``dask``/``distributed`` or ``ray`` is not installed, or
        when the cluster cannot be reached.  A local Ray instance is reused if one is running
        (and then not shut down).

    Notes
    -----
    Local worker processes are started with the ``spawn`` method, so a script that calls this
    must guard its entry point with ``if __name__ == "__main__":``.
    """
    parsed = parse_executor_spec(spec) if isinstance(spec, str) else spec
    n = max(1, workers or os.cpu_count() or 1)
    if parsed.kind == "local":
        manager = _local_executor(n)
    elif parsed.kind == "dask":
        manager = _dask_executor(parsed.address, n)
    else:
        manager = _ray_executor(parsed.address, n)
    with manager as executor:
        yield executor


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Make processes started inside the block use one BLAS/OpenMP thread (unless set).

    A pool runs one worker per CPU; worker BLAS threads on top of that oversubscribe the CPUs
    (planning 2.5 times slower measured on two CPUs).  The libraries read these variables when
    they load, so they must be in the environment the workers are spawned with.  Dask's
    workers get the same setting from its nanny, which keeps the executors' results equal.
    """
    added = [k for k in _THREAD_VARIABLES if k not in os.environ]
    for k in added:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


@contextmanager
def _local_executor(workers: int) -> Iterator[Executor]:
    # spawn, not fork: forking a process that already runs threads (a progress bar, a Dask
    # client) can deadlock the child.  Workers start on demand, so the environment holds for
    # the whole block.
    with _single_threaded_children():
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("spawn"))
        failed = True
        try:
            yield pool
            failed = False
        finally:
            pool.shutdown(wait=True, cancel_futures=failed)


def _missing(package: str, install: str) -> BatchSpecError:
    return BatchSpecError(f"this executor needs the optional package {package!r}, which is not "
                          f"installed; pip install {install}", source="--executor")


@contextmanager
def _dask_executor(address: str | None, workers: int) -> Iterator[Executor]:
    try:
        import distributed
    except ImportError:
        raise _missing("distributed", "distributed") from None  # it brings dask
    cluster = None
    try:
        if address is None:
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                               processes=True, dashboard_address=None)
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(address, timeout=_DASK_CONNECT_TIMEOUT)
    except OSError as e:  # TimeoutError and refused connections
        if cluster is not None:
            cluster.close()
        where = address or "a local cluster"
        raise BatchSpecError(f"cannot reach the Dask scheduler at {where} ({_one_line(str(e))});"
                             " check the address and that the scheduler is running",
                             source="--executor") from None
    try:
        # pure=False: equal tasks are distinct runs (their timings differ), not one cached key.
        executor = client.get_executor(pure=False)
        failed = True
        try:
            yield executor
            failed = False
        finally:
            executor.shutdown(wait=not failed)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class _RayExecutor(Executor):
    """A :class:`concurrent.futures.Executor` over Ray tasks.

    Ray (as of 2.x) ships no ``concurrent.futures`` adapter; each call becomes a ``ray.remote``
    task of one CPU, and its future is the task's ``ObjectRef.future()``.
    """

    def __init__(self, ray: Any) -> None:
        self._ray = ray
        self._remote: dict[Callable[..., Any], Any] = {}
        self._refs: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False

    def submit(self, fn: Callable[_P, _T], /, *args: _P.args,
               **kwargs: _P.kwargs) -> Future[_T]:
        with self._lock:
            if self._closed:
                raise RuntimeError("cannot schedule new futures after shutdown")
            remote = self._remote.get(fn)
            if remote is None:
                remote = self._remote[fn] = self._ray.remote(num_cpus=1)(fn)
            ref = remote.remote(*args, **kwargs)
            self._refs.append(ref)
        future: Future[_T] = ref.future()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        with self._lock:
            self._closed = True
            refs, self._refs = self._refs, []
        if cancel_futures:
            for ref in refs:
                self._ray.cancel(ref)
        if wait and refs and not cancel_futures:
            self._ray.wait(refs, num_returns=len(refs))


@contextmanager
def _ray_executor(address: str | None, workers: int) -> Iterator[Executor]:
    try:
        import ray
    except ImportError:
        raise _missing("ray", "ray") from None
    owned = not ray.is_initialized()
    if owned:
        try:
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
            else:
                ray.init(address=address, logging_level=logging.WARNING)
        except (ConnectionError, TimeoutError, OSError) as e:
            raise BatchSpecError(f"cannot reach the Ray cluster at {address or 'localhost'} "
                                 f"({_one_line(str(e))}); check the address",
                                 source="--executor") from None
        except ValueError as e:  # e.g. Ray Client without ray[client] installed
            raise BatchSpecError(f"cannot start Ray for {address or 'ray'}: {_one_line(str(e))}",
                                 source="--executor") from None
    executor = _RayExecutor(ray)
    failed = True
    try:
        yield executor
        failed = False
    finally:
        executor.shutdown(wait=not failed, cancel_futures=failed)
        if owned:
            ray.shutdown()


# -- tables and summaries ------------------------------------------------------------------------


def _natural(text: str) -> tuple[tuple[int, int, str], ...]:
    """Sort key that orders embedded numbers by value (``s2`` before ``s10``)."""
    return tuple((1, int(p), "") if p.isdigit() else (0, 0, p)
                 for p in re.split(r"(\d+)", text) if p)


def sort_results(results: Iterable[BatchResult]) -> list[BatchResult]:
    """Results sorted by (scenario, seed, source), numbers in names by value: the order of the
    tables."""
    return sorted(results, key=lambda r: (_natural(r.scenario),
                                          -1 if r.seed is None else r.seed,
                                          _natural(r.source or "")))


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_results_csv(results: Iterable[BatchResult], path: str | os.PathLike[str], *,
                      simulate: bool | None = None) -> Path:
    """Write the results table to ``path`` atomically (a temporary file, then a rename).

    Parameters
    ----------
    results:
        The results, in any order: rows are written sorted by (scenario, seed)
        (:func:`sort_results`), so tables from different executors compare line by line.
    path:
        The CSV file; its folder is created if missing.
    simulate:
        Whether to add :data:`SIMULATION_COLUMNS`; by default when any result was simulated.

    Returns
    -------
    Path
        ``path``.  Columns: :data:`RESULT_COLUMNS` (and :data:`SIMULATION_COLUMNS`); empty
        cells for unknown values; floats at full precision (``inf`` where there is no bound).
    """
    rows = sort_results(results)
    with_sim = any(r.simulated for r in rows) if simulate is None else simulate
    columns = RESULT_COLUMNS + (SIMULATION_COLUMNS if with_sim else ())
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        row = r.row()
        writer.writerow([_cell(row.get(c)) for c in columns])
    return write_atomically(path, buffer.getvalue())


@dataclass(frozen=True)
class BatchSummary:
    """Figures of a whole batch (see :func:`summarise`).

    Attributes
    ----------
    total, succeeded:
        Number of tasks, and of those that succeeded.
    failures:
        Stage -> ``(scenario, reason)`` of every task that failed there, sorted by scenario.
    worst_separation:
        ``(scenario, ratio)`` of the least ``min_separation_ratio`` of the successful plans.
    worst_clearance:
        ``(scenario, metres)`` of the least finite ``min_clearance`` of the successful plans.
    worst_arrival_spread:
        ``(scenario, seconds)`` of the largest tracked arrival spread (simulated batches).
    median_plan_seconds, p95_plan_seconds:
        Median and 95th percentile [s] of the planning wall time, over the tasks that reached
        planning (successful or not).
    """

    total: int
    succeeded: int
    failures: dict[str, tuple[tuple[str, str], ...]]
    worst_separation: tuple[str, float] | None
    worst_clearance: tuple[str, float] | None
    worst_arrival_spread: tuple[str, float] | None
    median_plan_seconds: float | None
    p95_plan_seconds: float | None

    @property
    def success_rate(self) -> float:
        """Share of tasks that succeeded, in [0, 1] (1 for an empty batch)."""
        return self.succeeded / self.total if self.total else 1.0

    def lines(self, examples: int = 2) -> list[str]:
        """The summary as plain text lines, with up to ``examples`` reasons per stage."""
        out = [f"success {self.succeeded}/{self.total} ({100 * self.success_rate:.1f} %)"]
        for stage, items in self.failures.items():
            out.append(f"failed at {stage}: {len(items)}")
            out.extend(f"  {name}: {reason}" for name, reason in items[:examples])
            if len(items) > examples:
                out.append(f"  ... and {len(items) - examples} more")
        if self.worst_separation is not None:
            name, value = self.worst_separation
            out.append(f"worst separation ratio {value:.3f} ({name}; >= 1 is safe)")
        if self.worst_clearance is not None:
            name, value = self.worst_clearance
            out.append(f"worst clearance {value:.3f} m ({name}; >= 0 is clear)")
        if self.worst_arrival_spread is not None:
            name, value = self.worst_arrival_spread
            out.append(f"worst tracked arrival spread {value:.3f} s ({name})")
        if self.median_plan_seconds is not None and self.p95_plan_seconds is not None:
            out.append(f"plan time median {self.median_plan_seconds:.3f} s, "
                       f"p95 {self.p95_plan_seconds:.3f} s")
        return out


def summarise(results: Sequence[BatchResult]) -> BatchSummary:
    """Success rate, failures by stage, worst safety margins and plan-time percentiles."""
    ok = [r for r in results if r.success]
    failures: dict[str, list[tuple[str, str]]] = {}
    for r in sort_results(r for r in results if not r.success):
        failures.setdefault(r.stage, []).append((r.scenario, r.reason))

    def worst(values: list[tuple[str, float]], largest: bool = False) -> tuple[str, float] | None:
        finite = [(n, v) for n, v in values if math.isfinite(v)]
        if not finite:
            return None
        return (max if largest else min)(finite, key=lambda nv: nv[1])

    times = [r.plan_seconds for r in results if r.plan_seconds is not None]
    return BatchSummary(
        total=len(results),
        succeeded=len(ok),
        failures={stage: tuple(items) for stage, items in sorted(failures.items())},
        worst_separation=worst([(r.scenario, r.min_separation_ratio) for r in ok
                                if r.min_separation_ratio is not None]),
        worst_clearance=worst([(r.scenario, r.min_clearance) for r in ok
                               if r.min_clearance is not None]),
        worst_arrival_spread=worst([(r.scenario, r.arrival_spread) for r in ok
                                    if r.arrival_spread is not None], largest=True),
        median_plan_seconds=float(np.median(times)) if times else None,
        p95_plan_seconds=float(np.percentile(times, 95.0)) if times else None,
    )
