"""The ``swarmsync`` command line: a thin Typer skin over the library.

Exit codes (DESIGN.md): 0 ok, 1 verification failed, 2 invalid input, 3 no feasible plan.
Errors are one line naming the file, the field and the fix; never a traceback.  A scenario
that no attempt of the recovery ladder planned gets its reason, then one line per attempt.
"""

from __future__ import annotations

import inspect
import json
import logging
import math
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text
from typer.core import TyperCommand, TyperGroup

from swarmsync.errors import (
    InfeasiblePlanError,
    NoPathError,
    PlanFileError,
    ScenarioError,
    SwarmsyncError,
)


def _bare_flags(params: list[Any]) -> list[Any]:
    """``params`` with no type shown in the help for a flag: Typer 0.29 writes ``<bool>``
    after every one (``--help`` too), as if it took a value."""
    for param in params:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    return params


class _Group(TyperGroup):
    """The command group, its flags shown without a type (:func:`_bare_flags`)."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _bare_flags(super().get_params(ctx))


class _Command(TyperCommand):
    """A command, its flags shown without a type (:func:`_bare_flags`)."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _bare_flags(super().get_params(ctx))


app = typer.Typer(
    cls=_Group,
    name="swarmsync",
    help="Cooperative multi-drone trajectory planning with simultaneous arrival.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console(soft_wrap=True)
err = Console(stderr=True, soft_wrap=True)

EXIT_OK, EXIT_VERIFY, EXIT_INPUT, EXIT_INFEASIBLE = 0, 1, 2, 3
T = TypeVar("T")

#: The packages whose versions decide plans (which of several equal-cost vertices a solver
#: returns), printed by ``swarmsync --version`` for a bug report.
_DECIDING = ("numpy", "scipy", "highspy", "clarabel", "osqp")


def _show_version(value: bool) -> None:
    if not value:
        return
    import platform
    from importlib import metadata

    from swarmsync import __version__

    def version(package: str) -> str:
        try:
            return metadata.version(package)
        except metadata.PackageNotFoundError:
            return "not installed"

    deciding = ", ".join(f"{p} {version(p)}" for p in _DECIDING)
    typer.echo(f"swarmsync {__version__} (Python {platform.python_version()}; {deciding})")
    raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_show_version, is_eager=True,
        help="Print the version, and those of the solvers that decide plans, and exit.")
        ] = False) -> None:
    """Cooperative multi-drone trajectory planning with simultaneous arrival."""


def _run(fn: Callable[[], T]) -> T:
    """Call ``fn`` mapping swarmsync errors to one-line messages and exit codes (a plan
    that failed after attempts of the recovery ladder: its reason, then one line each)."""
    try:
        return fn()
    except (ScenarioError, PlanFileError) as e:
        err.print(f"[bold red]error:[/] {escape(str(e))}", highlight=False)
        raise typer.Exit(EXIT_INPUT) from None
    except (NoPathError, InfeasiblePlanError) as e:
        stage = f" [{e.stage}]" if isinstance(e, InfeasiblePlanError) else " [search]"
        attempts = e.attempts if isinstance(e, InfeasiblePlanError) else ()
        reason = e.reason if isinstance(e, InfeasiblePlanError) else str(e)
        err.print(f"[bold red]no feasible plan{escape(stage)}:[/] {escape(reason)}",
                  highlight=False)
        if attempts:  # (a large fleet's ladder can name a dozen: one line each)
            err.print(f"attempts that did not plan ({len(attempts)}):", highlight=False)
            for k, why in enumerate(attempts, 1):
                err.print(f"  {k}. {escape(why)}", highlight=False)
        raise typer.Exit(EXIT_INFEASIBLE) from None
    except SwarmsyncError as e:
        err.print(f"[bold red]error:[/] {escape(str(e))}", highlight=False)
        raise typer.Exit(EXIT_INFEASIBLE) from None
    except OSError as e:  # a file that cannot be read or written (checked up front mostly)
        raise _input_error(f"{_os_why(e)}; check the path and its permissions") from None


def _os_why(e: OSError) -> str:
    """``"out/plan.json: Permission denied"``: an OS error on one line."""
    where = f"{e.filename}: " if e.filename else ""
    return where + (e.strerror or type(e).__name__)


def _writable(path: Path, what: str) -> None:
    """Check, before any work is done, that folder ``path`` (the ``-o`` option, or the
    folder of its file) can be made and written into, so that a bad one loses nothing: the
    missing folders are made and a file is written there, then all of it is removed again
    (a bad scenario leaves no empty folder behind)."""
    missing = []
    at = path
    while not at.exists() and at != at.parent:
        missing.append(at)  # deepest first
        at = at.parent
    if not at.is_dir():
        raise _input_error(f"-o {what}: {at} is a file, not a folder; choose another place")
    try:
        for folder in reversed(missing):
            folder.mkdir()
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        raise _input_error(f"-o {what}: cannot write there ({_os_why(e)}); choose another "
                           "place") from None
    finally:
        for folder in missing:
            try:
                folder.rmdir()
            except OSError:
                pass  # not made, or no longer empty


def _out_dir(path: Path) -> Path:
    """``path`` (the ``-o`` option) as an output folder (:func:`_writable`)."""
    _writable(path, str(path))
    return path


def _out_file(path: Path) -> Path:
    """``path`` (the ``-o`` option) as an output file (:func:`_writable` for its folder)."""
    if path.is_dir():
        raise _input_error(f"-o {path}: is a folder; give a file name")
    _writable(path.parent, str(path))
    return path


#: Drones a table lists whole; of a larger fleet it lists this many, the ones to look at
#: first (``--all-drones``: every one).
_TABLE_DRONES = 20

#: The option that lists every drone of a large fleet in a command's table.
_AllDrones = Annotated[bool, typer.Option(
    "--all-drones", help=f"List every drone in the table; of more than {_TABLE_DRONES}, "
    f"it lists the {_TABLE_DRONES} to look at first.")]


def _first_rows(keys: list[Any], n: int, what: str, all_drones: bool,
                ) -> tuple[list[int], str | None]:
    """The rows (drone indices, in fleet order) of a table of ``n`` drones, and its
    caption: every one when ``all_drones`` or ``n`` is at most :data:`_TABLE_DRONES`;
    otherwise that many, taken in turn from the front of each key's order (the least first,
    ``nan`` last), and a caption that says which (``what``) and how to list all."""
    if all_drones or n <= _TABLE_DRONES or not keys:
        return list(range(n)), None
    import numpy as np

    ranked = [np.argsort(np.nan_to_num(np.asarray(key, dtype=float), nan=np.inf),
                         kind="stable").tolist() for key in keys]
    chosen: dict[int, None] = {}
    for at in range(n):
        for ranking in ranked:
            if len(chosen) < _TABLE_DRONES:
                chosen.setdefault(ranking[at])
    return sorted(chosen), f"{_TABLE_DRONES} of {n} drones, {what}; --all-drones lists all"


def _summary(scenario: Any, plan: Any, report: Any, all_drones: bool = False) -> Table:
    keys = [report.min_separation] + ([report.min_clearance] if len(scenario.zones) else [])
    near = "nearest each other or a keep-out zone" if len(scenario.zones) else "nearest each other"
    rows, caption = _first_rows(keys, len(plan.drones), near, all_drones)
    table = Table(title=f"{escape(plan.scenario)}: common arrival at {plan.arrival_time:.2f} s",
                  caption=caption)
    for col in ("drone", "goal", "path \\[m]", "arrival \\[s]", "min sep \\[m]", "min clear \\[m]",
                "peak v \\[m/s]", "peak a \\[m/s²]"):
        table.add_column(col, justify="left" if col in ("drone", "goal") else "right")
    for i in rows:
        d = plan.drones[i]
        table.add_row(
            escape(d.id), escape(d.goal), f"{report.path_length[i]:.1f}",
            f"{d.trajectory.breaks[-1]:.2f}",
            f"{report.min_separation[i]:+.2f}" if len(plan.drones) > 1 else "-",
            f"{report.min_clearance[i]:+.2f}" if len(scenario.zones) else "-",
            f"{report.peak_speed[i]:.2f}", f"{report.peak_acceleration[i]:.2f}",
        )
    return table


def _stage_line(plan: Any) -> str:
    secs = plan.stats.get("stage_seconds", {})
    parts = [f"{k} {1000 * v:.1f}" for k, v in secs.items() if k != "total"]
    return f"stage times \\[ms]: {', '.join(parts)}; total {1000 * secs.get('total', 0):.1f} ms"


class _Progress(logging.Handler):
    """A plan's progress on standard error, from the pipeline's log (``swarmsync.pipeline``).

    With ``verbose``, one line per stage as it ends (consecutive laps of one stage, such as
    the many programs of ``qp_solve``, summed into one line, shown so far every
    :attr:`EVERY` seconds) and one per attempt of the recovery ladder and why it did not
    plan.  Otherwise, on a terminal, one transient
    status line with the attempt, the last stage that ended and the time so far (read as
    the line is drawn, :meth:`__rich__`); nothing when standard error is not a terminal.
    """

    #: Stages whose laps alternate (one build and one solve per program): one line for both.
    TOGETHER = ("qp_build", "qp_solve")
    #: Stages that can lap again right after a lap: their line waits for the next record.
    #: Any other stage's line is printed at once (the search's waited for the assignment's
    #: lap: nine minutes at 1,024 drones, as if the search were running).
    REPEATS = ("initial", *TOGETHER)
    #: Seconds after which laps summed into one line are shown so far (with ``verbose``).
    EVERY = 10.0

    def __init__(self, verbose: bool) -> None:
        super().__init__(logging.DEBUG)
        self.verbose = verbose
        self.start = time.perf_counter()
        self.attempt = ""
        self.pending: dict[str, float] = {}  # consecutive laps: seconds per stage
        self.ended = 0.0  # when the last of them ended
        self.shown = 0.0  # when the last line was printed
        self.doing = "planning"  # the status line, without its clock

    def emit(self, record: logging.LogRecord) -> None:
        now = time.perf_counter() - self.start
        stage = getattr(record, "stage", None)
        if stage is not None:
            joins = stage in self.pending or (stage in self.TOGETHER and
                                              set(self.pending) <= set(self.TOGETHER))
            if not joins:
                self.print_pending()
            self.pending[stage] = self.pending.get(stage, 0.0) + float(
                getattr(record, "seconds", 0.0))
            self.ended = now
            if stage not in self.REPEATS:
                self.print_pending()
            elif now - self.shown >= self.EVERY:  # a long stage: its laps so far
                self._line(now, f"{self._laps()} so far")
            done = (f"trajectory programs {sum(self.pending.values()):.0f} s"
                    if stage in self.TOGETHER else f"{stage} done")
        else:
            self.print_pending()
            message = record.getMessage()
            self._line(now, message)
            if getattr(record, "attempt", None) is not None:  # an attempt starts
                self.attempt, _, message = message.partition(", ")
                self.attempt += ", "  # (its grid follows it, not the attempt again)
            done = message if len(message) < 60 else message[:57] + "..."
        self.doing = f"planning: {escape(self.attempt)}{escape(done)}"

    def __rich__(self) -> Text:
        """The status line, its clock read as it is drawn (a stage can run for minutes
        between two records: the assignment of 1,024 drones for nine)."""
        return Text.from_markup(f"{self.doing}, {time.perf_counter() - self.start:.0f} s")

    def print_pending(self) -> None:
        """The line of the laps summed so far, if any."""
        if self.pending:
            text = self._laps()
            self.pending = {}
            self._line(self.ended, text)

    def _laps(self) -> str:
        return ", ".join(f"{stage} {seconds:.3f} s" for stage, seconds in self.pending.items())

    def _line(self, when: float, text: str) -> None:
        self.shown = when
        if self.verbose:
            err.print(f"{when:8.2f} s  {escape(text)}", highlight=False)


@contextmanager
def _progress(verbose: bool) -> Iterator[None]:
    """Show a plan's progress while the block runs (see :class:`_Progress`)."""
    logger = logging.getLogger("swarmsync.pipeline")
    handler = _Progress(verbose)
    level = logger.level
    logger.setLevel(logging.DEBUG)
    logger.addHandler(handler)
    try:
        if not verbose and err.is_terminal:
            with err.status(handler, spinner="dots"):  # (redrawn ten times a second)
                yield
        else:
            yield
    finally:
        handler.print_pending()
        logger.removeHandler(handler)
        logger.setLevel(level)


def _plan_to(scenario_path: Path | None, out_dir: Path, figures: bool,
             packaged: str | None = None, reproducible: bool = False,
             verbose: bool = False, options: Any = None,
             all_drones: bool = False) -> tuple[Any, Any, Any]:
    from swarmsync.pipeline import plan_detailed
    from swarmsync.plan import save_plan
    from swarmsync.scenario import load_scenario, packaged_scenario

    _out_dir(out_dir)

    def go() -> tuple[Any, Any, Any]:
        sc = packaged_scenario(packaged) if packaged else load_scenario(scenario_path or "")
        with _progress(verbose):
            result = plan_detailed(sc, options)
        save_plan(result.plan, out_dir / "plan.json", reproducible=reproducible)
        return sc, result, result.report

    sc, result, report = _run(go)
    out.print(_summary(sc, result.plan, report, all_drones))
    out.print(_stage_line(result.plan), highlight=False)
    ratio = report.min_separation_ratio
    ratio_text = f"{ratio:.3f} (>= 1 is safe)" if math.isfinite(ratio) else "- (one drone)"
    out.print(f"min separation ratio {ratio_text}; plan verified; wrote "
              f"{out_dir / 'plan.json'}", highlight=False, markup=False)
    recovery = result.plan.stats.get("recovery") or []
    if recovery:  # (why the plan took the time it did: plan.json keeps them, stats.recovery)
        out.print(f"planned after attempts that did not plan ({len(recovery)}):",
                  highlight=False, markup=False)
        for k, why in enumerate(recovery, 1):
            out.print(f"  {k}. {why}", highlight=False, markup=False)
    extended = result.plan.stats.get("arrival_time_extended")
    if extended and sc.arrival_time is not None:
        out.print(f"note: arrival_time {extended['from']:g} s is too short for the limits; "
                  f"planned for {extended['to']:.2f} s (stats.arrival_time_extended)",
                  highlight=False, markup=False)
    if figures:
        from swarmsync import plotting

        try:
            paths = plotting.save_plan_figures(sc, result, out_dir)
        except OSError as e:
            raise _input_error(f"{out_dir / 'plan.json'} is written, but not its figures "
                               f"({_os_why(e)}); free the path or plan with --no-figures"
                               ) from None
        out.print("figures: " + ", ".join(str(p) for p in paths), highlight=False,
                  markup=False)
    return sc, result, report


def _planner_options(time_budget: float | None, acceleration_weight: float | None) -> Any:
    """The ``PlannerOptions`` of the command line's flags, or ``None`` (the defaults) when
    none is given; a ``--time-budget`` that is not a positive number of seconds, or an
    ``--acceleration-weight`` that ``PlannerOptions`` refuses, is an input error (exit 2)."""
    from swarmsync.pipeline import MAX_ACCELERATION_WEIGHT, PlannerOptions

    if time_budget is not None and not time_budget > 0:  # (NaN too)
        raise _input_error(f"--time-budget: must be a positive number of seconds, got "
                           f"{time_budget:g}; leave it out for no limit")
    flags = {"time_budget": time_budget, "acceleration_weight": acceleration_weight}
    given: dict[str, Any] = {name: value for name, value in flags.items() if value is not None}
    try:
        return PlannerOptions(**given) if given else None
    except ValueError:
        raise _input_error(f"--acceleration-weight: must be a number in "
                           f"[0, {MAX_ACCELERATION_WEIGHT:g}] (s^2), got {acceleration_weight:g}; "
                           "0 plans minimum-jerk trajectories, and leaving it out takes the "
                           "default") from None


_AccelerationWeight = Annotated[float | None, typer.Option(
    "--acceleration-weight", metavar="S2",
    help="Weight \\[s^2] of the squared acceleration in the trajectories' cost (jerk + "
    "weight x acceleration, both squared and integrated), 0 to 100; 0 gives the paper's "
    "minimum jerk; default: 0.02 (docs/method.md, section 3).", show_default=False)]


@app.command("plan", cls=_Command)
def plan_cmd(
    scenario: Annotated[Path, typer.Argument(help="Scenario file (YAML or JSON).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")] = Path("out"),
    figures: Annotated[bool, typer.Option(help="Write figures next to plan.json.")] = True,
    reproducible: Annotated[bool, typer.Option(
        help="Leave wall-clock timings out of plan.json: byte-identical on every run.")] = False,
    verbose: Annotated[bool, typer.Option(
        "-v", "--verbose",
        help="Print each stage and each recovery attempt to stderr as it happens.")] = False,
    time_budget: Annotated[float | None, typer.Option(
        "--time-budget", metavar="SECONDS",
        help="Give up (exit 3) when no plan is found within this many seconds \\[s]; "
        "default: no limit.", show_default=False)] = None,
    all_drones: _AllDrones = False,
    acceleration_weight: _AccelerationWeight = None,
) -> None:
    """Plan a scenario: write OUT/plan.json (verified) and figures, print a summary.

    On a terminal a status line shows the attempt and the stage while it plans (large fleets
    take seconds to minutes); --verbose prints them line by line instead.
    """
    options = _planner_options(time_budget, acceleration_weight)
    _plan_to(scenario, output, figures, reproducible=reproducible, verbose=verbose,
             options=options, all_drones=all_drones)


@app.command("verify", cls=_Command)
def verify_cmd(
    scenario: Annotated[Path, typer.Argument(help="Scenario file.")],
    plan: Annotated[Path, typer.Argument(help="Plan file (swarmsync.plan/1).")],
    all_drones: _AllDrones = False,
) -> None:
    """Check a plan against a scenario with the independent verifier (exit 1 on failure)."""
    from swarmsync.plan import load_plan
    from swarmsync.scenario import load_scenario
    from swarmsync.verify import verify_plan

    sc, pl = _run(lambda: (load_scenario(scenario), load_plan(plan)))
    report = verify_plan(sc, pl)
    if report.ok:
        out.print(_summary(sc, pl, report, all_drones))
        out.print(f"[bold green]ok[/]: {escape(str(plan))} satisfies every check of "
                  f"{escape(str(scenario))}", highlight=False)
        return
    for v in report.violations:
        err.print(f"[bold red]violation[/] {v.kind}: {escape(v.message)}", highlight=False)
    err.print(f"{len(report.violations)} violation(s): {plan} fails verification",
              highlight=False, markup=False)
    raise typer.Exit(EXIT_VERIFY)


#: Drones per tracking process by default (``simulate --workers``): a process takes about a
#: second to start, which a share of fewer drones would not win back.
_DRONES_PER_WORKER = 8


def _simulate(sc: Any, pl: Any, out_dir: Path, plant: str, disturbance: bool,
              figures: bool, workers: int | None = None, all_drones: bool = False) -> None:
    from swarmsync.tracking import simulate, write_tracking

    if workers is None:
        workers = max(1, min(os.cpu_count() or 1, -(-len(pl.drones) // _DRONES_PER_WORKER)))
    with _tracking_bar(len(pl.drones), min(workers, len(pl.drones))) as tick:
        res = _run(lambda: simulate(sc, pl, plant=plant, disturbance=disturbance,  # type: ignore[arg-type]
                                    progress=tick, workers=workers))
    files = _run(lambda: write_tracking(res, out_dir))
    rows, caption = _first_rows(
        [[-d.max_position_error for d in res.drones],
         [math.nan if d.lag is None else -abs(d.lag) for d in res.drones]],
        len(res.drones), "furthest off their plans in place or time", all_drones)
    table = Table(title=f"MPC tracking on the {plant} plant", caption=caption)
    for col in ("drone", "planned arrival \\[s]", "tracked arrival \\[s]", "lag \\[s]",
                "max pos err \\[m]", "rms pos err \\[m]", "max vel err \\[m/s]"):
        table.add_column(col, justify="left" if col == "drone" else "right")
    def f(x: float | None, fmt: str = ".3f") -> str:
        return "-" if x is None or not math.isfinite(x) else format(x, fmt)

    for d in (res.drones[i] for i in rows):
        table.add_row(escape(d.id), f(d.planned_arrival, ".2f"), f(d.tracked_arrival, ".2f"),
                      f(d.lag), f(d.max_position_error), f(d.rms_position_error),
                      f(d.max_velocity_error))
    out.print(table)
    out.print(f"arrival spread {f(res.arrival_spread)} s, min separation ratio "
              f"{f(res.min_separation_ratio)}, min clearance {f(res.min_clearance)} m",
              highlight=False)
    if figures:
        from swarmsync import plotting

        files += _run(lambda: plotting.save_tracking_figures(sc, pl, res, out_dir))
    out.print("wrote " + ", ".join(str(p) for p in files), highlight=False, markup=False)


@contextmanager
def _tracking_bar(n_drones: int, processes: int = 1
                  ) -> Iterator[Callable[[int, int], None] | None]:
    """A progress bar of the simulated steps on standard error while the block runs, when
    it is a terminal (64 drones take half a minute on two processes); the callback for
    :func:`~swarmsync.tracking.simulate`, or ``None``."""
    if not err.is_terminal:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    on = f" on {processes} processes" if processes > 1 else ""
    with Progress(TextColumn(f"tracking {n_drones} drone(s){on}"), BarColumn(),
                  MofNCompleteColumn(), TextColumn("steps"), TimeElapsedColumn(), console=err,
                  transient=True) as bar:
        job = bar.add_task("tracking", total=None)

        def tick(done: int, total: int) -> None:
            bar.update(job, completed=done, total=total)

        yield tick


@app.command("simulate", cls=_Command)
def simulate_cmd(
    scenario: Annotated[Path, typer.Argument(help="Scenario file.")],
    plan: Annotated[Path, typer.Argument(help="Plan file.")],
    plant: Annotated[str, typer.Option(help="integrator or rotorpy.")] = "integrator",
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")] = Path("out"),
    disturbance: Annotated[bool, typer.Option(help="Wind gusts and noise.")] = True,
    figures: Annotated[bool, typer.Option(help="Write figures.")] = True,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Processes that share the drones' MPCs out (the result is the same); "
        "default: one per 8 drones, at most one per CPU.")] = None,
    all_drones: _AllDrones = False,
) -> None:
    """Track a plan with MPC in closed loop; write tracking.json, tracking.csv and figures."""
    from swarmsync.plan import load_plan
    from swarmsync.scenario import load_scenario

    if plant not in ("integrator", "rotorpy"):
        raise _input_error(f"--plant: unknown plant {plant!r}; use integrator or rotorpy")
    _out_dir(output)
    sc, pl = _run(lambda: (load_scenario(scenario), load_plan(plan)))
    _check_fits(sc, pl, plan, scenario)
    _simulate(sc, pl, output, plant, disturbance, figures, workers, all_drones)


#: Verifier findings that make a plan another scenario's (or no plan at all): tracking it
#: would measure nothing (a flight that leaves the world, or starts elsewhere, included).
_MISFITS = ("drones", "goal", "timing", "radius", "continuity", "start", "bounds")


def _check_fits(sc: Any, pl: Any, plan: Path, scenario: Path, warn: bool = True) -> None:
    """Refuse a plan that does not belong to the scenario (other drones, goals, radii, times,
    or broken flights: invalid input); with ``warn``, say when it belongs but fails
    verification."""
    from swarmsync.verify import verify_plan

    report = verify_plan(sc, pl)
    misfits = [v for v in report.violations if v.kind in _MISFITS]
    if misfits:
        more = f" (and {len(misfits) - 1} more)" if len(misfits) > 1 else ""
        raise _input_error(f"{plan}: is not a plan of {scenario}: {misfits[0].message}{more}; "
                           f"plan it with swarmsync plan {scenario}")
    if report.violations and warn:
        first = report.violations[0]
        err.print(f"warning: {plan} fails verification ({len(report.violations)} violation(s); "
                  f"{first.kind}: {first.message}); tracking it as it is", highlight=False,
                  markup=False)


@app.command("demo", cls=_Command)
def demo_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")] = Path(
        "out/demo"),
    simulate: Annotated[bool, typer.Option(help="Also track the plan with MPC.")] = True,
) -> None:
    """Plan the packaged paper scenario end to end, with figures and MPC tracking."""
    sc, result, _ = _plan_to(None, output, True, packaged="paper")
    if simulate:
        _simulate(sc, result.plan, output, "integrator", True, True)


@app.command("generate", cls=_Command)
def generate_cmd(
    family: Annotated[str, typer.Option(help="open, swap, ring or dense.")] = "open",
    drones: Annotated[int, typer.Option(help="Number of drones.")] = 5,
    goals: Annotated[int, typer.Option(help="Number of goals.")] = 3,
    zones: Annotated[int, typer.Option(help="Number of keep-out zones.")] = 14,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    output: Annotated[Path, typer.Option("-o", "--output", help="Scenario file to write.")] = Path(
        "scenario.yaml"),
) -> None:
    """Write a seeded random scenario of one family."""
    from swarmsync.generate import generate_scenario, write_scenario

    if output.suffix.lower() not in (".yaml", ".yml", ".json"):
        raise _input_error(f"-o {output}: cannot tell the format; use a .yaml, .yml or .json "
                           "name")
    _out_file(output)

    def go() -> Any:
        try:
            sc = generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=seed)
        except ValueError as e:
            if isinstance(e, ScenarioError):
                raise
            raise ScenarioError(str(e), source="<generate>") from None
        write_scenario(sc, output)
        return sc

    sc = _run(go)
    counts = ", ".join(f"{n} {what if n == 1 else what + 's'}" for n, what in (
        (len(sc.drones), "drone"), (len(sc.goals), "goal"), (len(sc.zones), "zone")))
    out.print(f"wrote {output}: {counts}", highlight=False, markup=False)


def _input_error(message: str) -> typer.Exit:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    return typer.Exit(EXIT_INPUT)


#: Most samples per second ``export --rate`` takes (a setpoint stream needs far fewer).
_MOST_RATE = 1000.0

#: Most samples a drone ``export --rate`` writes (a day at 10 Hz).
_MOST_SAMPLES = 1_000_000

#: Most frames ``animate`` draws (an hour at 30 frames per second), and most per second
#: (GIF delays are in hundredths of a second).
_MOST_FRAMES = 108_000
_MOST_FPS = 100


@app.command("export", cls=_Command)
def export_cmd(
    plan: Annotated[Path, typer.Argument(help="Plan file (swarmsync.plan/1).")],
    fmt: Annotated[str, typer.Option("--format", "-f",
                                     help="crazyswarm, qgc, geojson or csv.")],
    scenario: Annotated[Path | None, typer.Option(
        help="Scenario file: origin, altitude and zones (qgc and geojson need it).")] = None,
    rate: Annotated[float | None, typer.Option(
        help="Samples per second \\[Hz]: csv rows (10), geojson vertices (1), qgc waypoints "
             "(0.5).")] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")] = Path("out"),
) -> None:
    """Write a plan as Crazyswarm CSVs, QGroundControl missions, GeoJSON or sampled CSV."""
    from swarmsync.export import FORMATS, GEODETIC_FORMATS, ExportError, export
    from swarmsync.plan import load_plan
    from swarmsync.scenario import load_scenario

    if fmt not in FORMATS:
        raise _input_error(f"--format: unknown format {fmt!r}; use {', '.join(FORMATS)}")
    if fmt in GEODETIC_FORMATS and scenario is None:
        raise _input_error(f"--format {fmt} needs --scenario SCENARIO: its origin anchors the "
                           "geodetic coordinates")
    if rate is not None and not 0 < rate <= _MOST_RATE:
        raise _input_error(f"--rate: must be a positive number of samples per second, at most "
                           f"{_MOST_RATE:g}, got {rate}")
    _out_dir(output)

    def go() -> list[Path]:
        pl = load_plan(plan)
        sc = None
        if scenario is not None:
            sc = load_scenario(scenario)
            _check_fits(sc, pl, plan, scenario, warn=False)
        if rate is not None and rate * pl.arrival_time > _MOST_SAMPLES:
            raise _input_error(f"--rate {rate:g} over the {pl.arrival_time:g} s of {plan} is "
                               f"more than {_MOST_SAMPLES:,} samples a drone; lower --rate")
        if fmt in GEODETIC_FORMATS and sc is not None and sc.origin is None:
            raise ScenarioError(f"--format {fmt} needs the geodetic origin of the local frame; "
                                "add 'origin: {lat: ..., lon: ..., alt: ...}'",
                                source=str(scenario), field="origin")
        try:
            return export(pl, output, fmt, scenario=sc, rate=rate)
        except ExportError as e:  # the plan does not fit the format: invalid input, not exit 3
            message = str(e)
            where = "" if message.startswith(str(output)) else f"{plan}: "
            raise _input_error(f"{where}{message}") from None

    files = _run(go)
    if fmt == "crazyswarm" and rate is not None:
        out.print("note: --rate is ignored by crazyswarm (its polynomials are exact)",
                  highlight=False)
    out.print(_wrote(files), highlight=False, markup=False)


def _wrote(files: list[Path]) -> str:
    """``"wrote 2 file(s): a.csv, b.csv"``; more than four as their folder, the first two and
    the last (one a drone: 256 names would fill the terminal)."""
    if len(files) <= 4:
        return f"wrote {len(files)} file(s): " + ", ".join(str(p) for p in files)
    folder = Path(os.path.commonpath([str(p) for p in files]))
    names = [str(p.relative_to(folder)) for p in files]
    return (f"wrote {len(files)} files in {folder}{os.sep}: {names[0]}, {names[1]}, ..., "
            f"{names[-1]}")


def _check_tracked(tracked: Any, pl: Any, tracking: Path | None) -> None:
    """Refuse tracked positions of other drones, or of another flight, than the plan's."""
    import numpy as np

    from swarmsync.scenario import MAX_COORDINATE

    ids, planned = set(tracked.drone_ids), {d.id for d in pl.drones}
    if ids != planned:
        missing, extra = sorted(planned - ids), sorted(ids - planned)
        raise _input_error(f"{tracking}: tracks other drones than the plan (missing {missing}, "
                           f"unknown {extra}); give the tracking.csv of this plan")
    t = tracked.times
    if len(t) and (t[0] < -1.0 or t[-1] > 2.0 * pl.arrival_time + 60.0
                   or np.abs(tracked.positions).max() > MAX_COORDINATE):
        raise _input_error(f"{tracking}: its times ({t[0]:g} to {t[-1]:g} s) or positions do not "
                           f"fit the plan's flight of {pl.arrival_time:g} s; give the "
                           "tracking.csv of this plan")


@app.command("animate", cls=_Command)
def animate_cmd(
    scenario: Annotated[Path, typer.Argument(help="Scenario file.")],
    plan: Annotated[Path, typer.Argument(help="Plan file.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Animation file: .gif or .mp4.")
                      ] = Path("out/animation.gif"),
    tracking: Annotated[Path | None, typer.Option(
        help="tracking.csv of swarmsync simulate (or the tracking.json beside it): also draw "
             "the tracked positions.")] = None,
    fps: Annotated[int, typer.Option(help="Frames per second.")] = 10,
    duration: Annotated[float | None, typer.Option(
        help="Video length \\[s]; default 150 frames.")] = None,
) -> None:
    """Animate a plan (and its tracked flight) over the map as a GIF or MP4."""
    from swarmsync.animation import TrackingFileError, animate, load_tracked_paths
    from swarmsync.plan import load_plan
    from swarmsync.scenario import load_scenario

    if output.suffix.lower() not in (".gif", ".mp4"):
        raise _input_error(f"-o: {output} is neither .gif nor .mp4; name the file so")
    if fps <= 0 or (duration is not None and not duration > 0):
        raise _input_error("--fps and --duration must be positive")
    if fps > _MOST_FPS:
        raise _input_error(f"--fps {fps}: at most {_MOST_FPS} frames per second (a GIF's delays "
                           "are hundredths of a second); give a lower rate")
    if duration is not None and not duration * fps <= _MOST_FRAMES:
        raise _input_error(f"--duration {duration:g} at --fps {fps} is more than "
                           f"{_MOST_FRAMES} frames; give a shorter video")
    _out_file(output)
    sc, pl = _run(lambda: (load_scenario(scenario), load_plan(plan)))
    _check_fits(sc, pl, plan, scenario, warn=False)
    try:
        tracked = load_tracked_paths(tracking) if tracking is not None else None
    except TrackingFileError as e:
        raise _input_error(str(e)) from None
    if tracked is not None:
        _check_tracked(tracked, pl, tracking)
    path = _run(lambda: animate(sc, pl, output, tracking=tracked, fps=fps, duration=duration))
    out.print(f"wrote {path}", highlight=False, markup=False)


@app.command("batch", cls=_Command)
def batch_cmd(
    scenarios: Annotated[list[Path] | None, typer.Argument(
        help="Scenario files (YAML or JSON).", show_default=False)] = None,
    generate: Annotated[list[str] | None, typer.Option(
        "--generate", help="Generated scenarios family:N\\[:drones:goals:zones], seeds 0 to N-1 "
        "(repeatable; counts default to 5:3:14).", show_default=False)] = None,
    executor: Annotated[str, typer.Option(
        help="local, dask, dask://HOST:PORT, ray or ray://ADDR.")] = "local",
    workers: Annotated[int | None, typer.Option(
        min=1, help="Worker processes of a local executor (local, dask, ray); default: the "
        "number of CPUs.", show_default=False)] = None,
    simulate: Annotated[bool, typer.Option(
        "--simulate", help="Also track every plan with MPC (arrival spread, tracking error).")
                        ] = False,
    output: Annotated[Path, typer.Option("-o", "--output", help="Results CSV to write.")] = Path(
        "results.csv"),
    time_budget: Annotated[float | None, typer.Option(
        "--time-budget", metavar="SECONDS",
        help="Seconds \\[s] each scenario may take to find a plan before its row fails at "
        "the budget; default: no limit.", show_default=False)] = None,
    acceleration_weight: _AccelerationWeight = None,
) -> None:
    """Plan and verify many scenarios in parallel; write one CSV row per scenario.

    A scenario that fails is a row (stage and reason), so the exit code is 0 whenever the batch
    ran; 2 for bad arguments.
    """
    import os

    from rich.markup import escape
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from swarmsync import batch as bt

    planner = _planner_options(time_budget, acceleration_weight)

    def prepare() -> tuple[list[bt.BatchTask], bt.ExecutorSpec]:
        for p in scenarios or []:
            if p.is_dir():
                raise ScenarioError("is a folder, not a scenario file; give the files in it",
                                    source=str(p))
            if not p.is_file():
                raise ScenarioError("file not found; check the path", source=str(p))
        tasks = bt.file_tasks(scenarios or [], simulate=simulate, planner=planner)
        for spec in generate or []:
            tasks += bt.generator_tasks(spec, simulate=simulate, planner=planner)
        if not tasks:
            raise bt.BatchSpecError("nothing to run; give scenario files or --generate "
                                    "family:N", source="batch")
        return tasks, bt.parse_executor_spec(executor)

    tasks, spec = _run(prepare)
    if any(output.resolve() == p.resolve() for p in scenarios or []):
        raise _input_error(f"-o {output}: is one of the scenario files; choose another name")
    _out_file(output)

    def go() -> list[bt.BatchResult]:
        failed = 0
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                      console=err) as bar:
            job = bar.add_task(f"starting {executor}", total=len(tasks), failed=0)

            def tick(done: int, total: int, result: bt.BatchResult) -> None:
                nonlocal failed
                failed += not result.success
                bar.update(job, completed=done, failed=failed)

            with bt.make_executor(spec, min(workers or os.cpu_count() or 1, len(tasks))) as ex:
                bar.update(job, description="planning")
                results = bt.run_batch(tasks, ex, progress=tick)
        bt.write_results_csv(results, output, simulate=simulate)
        return results

    results = bt.sort_results(_run(go))
    table = Table(title=f"{len(results)} scenario(s) on {executor}")
    shown = results[:20]
    failures = any(not r.success for r in shown)

    def f(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    # headers on two lines, so that the eight columns with tracking fit 80 (with a failed
    # row's stage, nine, they fit while the names and stages are short: paper-800 and a
    # failure at search)
    heads = ["scenario", "ok", *(["stage"] if failures else []), "T \\[s]",
             "sep\nratio", "clear\n\\[m]", "plan\n\\[s]"]
    heads += ["spread\n\\[s]", "max err\n\\[m]"] if simulate else []
    rows = []
    for r in shown:
        cells = [escape(r.scenario), "yes" if r.success else "[red]no[/]",
                 *([r.stage] if failures else []), f(r.arrival_time, ".2f"),
                 f(r.min_separation_ratio, ".3f"), f(r.min_clearance, ".2f"),
                 f(r.plan_seconds, ".2f")]
        cells += [f(r.arrival_spread, ".3f"), f(r.max_position_error, ".3f")] if simulate else []
        rows.append(cells)
    # Every column keeps its width in a narrow terminal (in 80 columns a column of reasons
    # squeezed "yes" to "y…" and left itself none): the reasons are in the summary below
    # (two a stage) and in full in the CSV.
    # nine columns (a failed row's stage, and tracking) fit 80 without the edges' padding
    table.pad_edge = len(heads) < 9
    for at, col in enumerate(heads):
        width = max(len(line) for c in [col, *(row[at] for row in rows)]
                    for line in Text.from_markup(c).plain.splitlines())
        table.add_column(col, justify="left" if at < (3 if failures else 2) else "right",
                         no_wrap=True, min_width=width)
    for cells in rows:
        table.add_row(*cells)
    if len(results) > 20:
        table.caption = f"first 20 of {len(results)} rows; all in {escape(str(output))}"
    out.print(table)
    for line in bt.summarise(results).lines():
        out.print(line, highlight=False, markup=False)
    out.print(f"wrote {output}", highlight=False, markup=False)


@app.command("schema", cls=_Command)
def schema_cmd() -> None:
    """Print the JSON Schema of the scenario format."""
    from swarmsync.scenario import scenario_json_schema

    typer.echo(json.dumps(scenario_json_schema(), indent=2))


def _reflowed(doc: str) -> str:
    """``doc`` with each paragraph on one line: Typer (0.29) keeps a docstring's line breaks
    after its first paragraph, and the terminal then shows each source line as a ragged
    line of its own."""
    return "\n\n".join(" ".join(line.strip() for line in paragraph.splitlines())
                        for paragraph in doc.split("\n\n"))


for _command in app.registered_commands:
    if _command.help is None and _command.callback is not None:
        _command.help = _reflowed(inspect.getdoc(_command.callback) or "")


def main() -> None:  # pragma: no cover - console entry point
    app()
