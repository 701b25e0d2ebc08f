"""The command line: exit codes of DESIGN.md, one-line errors, files written atomically."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from swarmsync.cli import app

DATA = Path(__file__).parent / "data"
PAPER = Path(__file__).parents[1] / "src" / "swarmsync" / "scenarios" / "paper.yaml"
runner = CliRunner()


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    res = runner.invoke(app, ["plan", str(PAPER), "-o", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_plan_writes_a_verified_plan_and_figures(planned: Path) -> None:
    doc = json.loads((planned / "plan.json").read_text())
    assert doc["format"] == "swarmsync.plan/1"
    assert (planned / "map.png").stat().st_size > 10_000
    res = runner.invoke(app, ["verify", str(PAPER), str(planned / "plan.json")])
    assert res.exit_code == 0, res.output
    assert "satisfies every check" in res.output


def test_verify_exits_1_on_a_tampered_plan(planned: Path, tmp_path: Path) -> None:
    doc = json.loads((planned / "plan.json").read_text())
    doc["drones"][0]["pieces"][3]["control_points"][2] = [180.0, 150.0]  # into zone Z1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    res = runner.invoke(app, ["verify", str(PAPER), str(bad)])
    assert res.exit_code == 1
    assert "violation" in res.output


@pytest.mark.parametrize("name", sorted(p.name for p in (DATA / "bad").iterdir()
                                        if p.name != "EXPECTED.yaml")[:12])
def test_bad_scenarios_exit_2_with_one_line_and_no_output(name: str, tmp_path: Path) -> None:
    res = runner.invoke(app, ["plan", str(DATA / "bad" / name), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert name in res.output
    assert not (tmp_path / "o" / "plan.json").exists()


@pytest.mark.parametrize("name", sorted(p.name for p in (DATA / "infeasible").glob("*.yaml")))
def test_unplannable_scenarios_exit_3_naming_the_cause(name: str, tmp_path: Path) -> None:
    res = runner.invoke(app, ["plan", str(DATA / "infeasible" / name), "-o", str(tmp_path)])
    assert res.exit_code == 3, res.output
    assert "Traceback" not in res.output
    assert "zones Z" in res.output or "drones" in res.output
    assert not (tmp_path / "plan.json").exists()


def test_missing_plan_file_is_invalid_input(tmp_path: Path) -> None:
    res = runner.invoke(app, ["verify", str(PAPER), str(tmp_path / "nope.json")])
    assert res.exit_code == 2
    assert "file not found" in res.output


def test_simulate_writes_tracking(planned: Path, tmp_path: Path) -> None:
    res = runner.invoke(app, ["simulate", str(PAPER), str(planned / "plan.json"), "-o",
                              str(tmp_path), "--no-figures"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "tracking.json").read_text())
    assert doc["fleet"]["min_separation_ratio"] >= 1.0
    assert (tmp_path / "tracking.csv").exists()


def test_simulate_in_two_processes_writes_the_same_tracking(planned: Path,
                                                             tmp_path: Path) -> None:
    """--workers shares the drones' MPCs out over processes: the tracked flights written are
    the same byte for byte; --workers 0 is refused (exit 2)."""
    for workers in ("1", "2"):
        res = runner.invoke(app, ["simulate", str(PAPER), str(planned / "plan.json"), "-o",
                                  str(tmp_path / workers), "--no-figures", "--workers",
                                  workers])
        assert res.exit_code == 0, res.output
    one, two = ((tmp_path / w / "tracking.csv").read_bytes() for w in ("1", "2"))
    assert one == two
    res = runner.invoke(app, ["simulate", str(PAPER), str(planned / "plan.json"), "-o",
                              str(tmp_path / "0"), "--workers", "0"])
    assert res.exit_code == 2 and "--workers" in res.output


def test_generate_and_schema(tmp_path: Path) -> None:
    out = tmp_path / "s.yaml"
    res = runner.invoke(app, ["generate", "--family", "ring", "--drones", "6", "--goals", "3",
                              "--zones", "12", "--seed", "4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert out.exists()
    res = runner.invoke(app, ["schema"])
    assert res.exit_code == 0
    assert "drones" in json.loads(res.output)["properties"]


def test_an_overfull_goal_exits_3_naming_its_capacity(tmp_path: Path) -> None:
    res = runner.invoke(app, ["plan", str(DATA / "overfull" / "goal_ring_overfull.yaml"), "-o",
                              str(tmp_path), "--no-figures"])
    assert res.exit_code == 3, res.output
    assert "G1 at most 4" in res.output
    assert not (tmp_path / "plan.json").exists()


_BUDGET = "--time-budget: must be a positive number of seconds"
_WEIGHT = "--acceleration-weight: must be a number in [0, 100] (s^2)"


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--time-budget", "0", _BUDGET), ("--time-budget", "-1", _BUDGET),
    ("--time-budget", "nan", _BUDGET), ("--acceleration-weight", "-1", _WEIGHT),
    ("--acceleration-weight", "101", _WEIGHT), ("--acceleration-weight", "nan", _WEIGHT)])
def test_a_planner_flag_out_of_its_range_exits_2(flag: str, value: str, message: str,
                                                 tmp_path: Path) -> None:
    # a time budget that is not positive, an acceleration weight outside 0-100 s^2: one
    # line naming the flag and its range, nothing written, from plan and batch alike
    for command in (["plan", str(PAPER), "-o", str(tmp_path / "out")],
                    ["batch", str(PAPER), "-o", str(tmp_path / "r.csv")]):
        res = runner.invoke(app, [*command, flag, value])
        assert res.exit_code == 2, res.output
        assert message in res.output and "Traceback" not in res.output
    assert not list(tmp_path.iterdir())


def test_the_acceleration_weight_flag_plans_with_that_weight(tmp_path: Path) -> None:
    """``--acceleration-weight 0`` writes the plan ``PlannerOptions(acceleration_weight=0)``
    gives (minimum jerk, byte for byte with --reproducible), not the default's; and a
    batch's rows are planned with it too."""
    import swarmsync as ss
    from swarmsync.plan import save_plan

    out = tmp_path / "out"
    res = runner.invoke(app, ["plan", str(PAPER), "-o", str(out), "--no-figures",
                              "--reproducible", "--acceleration-weight", "0"])
    assert res.exit_code == 0, res.output
    paper = ss.load_scenario(PAPER)
    for weight, name in ((0.0, "jerk.json"), (None, "default.json")):
        options = None if weight is None else ss.PlannerOptions(acceleration_weight=weight)
        save_plan(ss.plan(paper, options), tmp_path / name, reproducible=True)
    written = (out / "plan.json").read_bytes()
    assert written == (tmp_path / "jerk.json").read_bytes()
    assert written != (tmp_path / "default.json").read_bytes()
    ratios = {}
    for weight in ("0", None):
        flag = [] if weight is None else ["--acceleration-weight", weight]
        res = runner.invoke(app, ["batch", str(PAPER), "-o", str(tmp_path / "r.csv"),
                                  "--workers", "1", *flag])
        assert res.exit_code == 0, res.output
        (row,) = csv.DictReader((tmp_path / "r.csv").open())
        ratios[weight] = float(row["min_separation_ratio"])
    jerk = ss.plan(paper, ss.PlannerOptions(acceleration_weight=0.0))
    assert ratios["0"] == pytest.approx(ss.verify_plan(paper, jerk).min_separation_ratio)
    assert ratios["0"] != pytest.approx(ratios[None])


def test_a_spent_time_budget_exits_3_naming_it_and_writes_no_plan(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = runner.invoke(app, ["plan", str(PAPER), "-o", str(out), "--time-budget", "1e-6"])
    assert res.exit_code == 3, res.output
    assert "no plan within the time budget of 1e-06 s" in res.output
    assert not (out / "plan.json").exists()
    res = runner.invoke(app, ["batch", str(PAPER), "-o", str(tmp_path / "r.csv"),
                              "--time-budget", "1e-6", "--workers", "1"])
    assert res.exit_code == 0, res.output  # a row that failed, not a failed batch
    (row,) = csv.DictReader((tmp_path / "r.csv").open())
    assert row["success"] == "False" and "time budget" in row["reason"]


def test_a_scenario_no_attempt_plans_exits_3_with_each_attempt_on_a_line(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Exit 3: the reason on the first line, then the attempts of the recovery ladder
    numbered, one a line (a large fleet's ladder names a dozen), and no plan written."""
    import swarmsync.pipeline as pl

    real = pl.solve_decomposed

    def failing(*args: object, **kwargs: object) -> object:  # every pair 0-1 inseparable
        _, rel, dec = real(*args, **kwargs)
        return None, rel, replace(dec, failed=[0, 1], proven_infeasible=True)

    monkeypatch.setattr(pl, "solve_decomposed", failing)
    res = runner.invoke(app, ["plan", str(PAPER), "-o", str(tmp_path / "out")])
    assert res.exit_code == 3, res.output
    first, header, *attempts = res.stderr.splitlines()
    assert first.startswith("no feasible plan [joint_qp]: ") and "tried" not in first
    assert header == f"attempts that did not plan ({len(attempts)}):" and len(attempts) >= 2
    for k, line in enumerate(attempts, 1):
        assert line.startswith(f"  {k}. drones UAV1, UAV2 cannot all be separated on ")
    assert not (tmp_path / "out" / "plan.json").exists()


def test_verbose_plan_reports_stages_and_attempts_on_stderr(tmp_path: Path) -> None:
    """``plan -v``: each stage as it ends and the attempt on stderr, the summary on stdout
    unchanged; without it nothing goes to stderr (not a terminal)."""
    res = runner.invoke(app, ["plan", str(PAPER), "-o", str(tmp_path), "--no-figures", "-v"])
    assert res.exit_code == 0, res.output
    lines = res.stderr.splitlines()
    assert any("attempt 1: 5 drones" in line for line in lines)
    stages = [line.split()[2] for line in lines if "attempt" not in line]
    assert stages[0] == "roadmap" and stages[-1] == "verify"
    assert "timing" in stages and "initial" in stages
    assert "common arrival" in res.stdout and "common arrival" not in res.stderr
    quiet = runner.invoke(app, ["plan", str(PAPER), "-o", str(tmp_path), "--no-figures"])
    assert quiet.exit_code == 0 and quiet.stderr == ""


def test_progress_sums_the_laps_of_one_stage_into_one_line(monkeypatch) -> None:
    """The many laps of the trajectory programs (one build and one solve per program)
    make one line; the next stage starts a new one, and an attempt flushes the lines
    before it."""
    import logging

    from swarmsync import cli

    printed: list[str] = []
    monkeypatch.setattr(cli._Progress, "_line", lambda self, when, text: printed.append(text))
    progress = cli._Progress(verbose=True)
    log = logging.getLogger("test.progress")

    def lap(stage: str, seconds: float) -> logging.LogRecord:
        return log.makeRecord(log.name, logging.DEBUG, __file__, 0, "stage", (), None,
                              extra={"stage": stage, "seconds": seconds})

    for record in (lap("rsfc", 0.5), lap("qp_build", 0.25), lap("qp_solve", 1.0),
                   lap("qp_build", 0.25), lap("qp_solve", 2.0)):
        progress.emit(record)
    progress.emit(log.makeRecord(log.name, logging.INFO, __file__, 0, "attempt %d did not "
                                 "plan: %s", (1, "why"), None))
    progress.emit(lap("verify", 0.125))
    progress.print_pending()
    assert printed == ["rsfc 0.500 s", "qp_build 0.500 s, qp_solve 3.000 s",
                       "attempt 1 did not plan: why", "verify 0.125 s"]


def test_progress_prints_a_stage_that_does_not_repeat_at_once(monkeypatch) -> None:
    """A stage that cannot lap again right away (the search before the assignment) gets its
    line as it ends, not with the next record (at 1,024 drones the assignment's, nine
    minutes later); one that can (the per-drone programs) waits for it."""
    import logging

    from swarmsync import cli

    printed: list[str] = []
    monkeypatch.setattr(cli._Progress, "_line", lambda self, when, text: printed.append(text))
    progress = cli._Progress(verbose=True)
    log = logging.getLogger("test.progress")

    def lap(stage: str, seconds: float) -> None:
        progress.emit(log.makeRecord(log.name, logging.DEBUG, __file__, 0, "stage", (), None,
                                     extra={"stage": stage, "seconds": seconds}))

    lap("roadmap", 1.0)
    lap("search", 2.5)
    assert printed == ["roadmap 1.000 s", "search 2.500 s"]
    lap("initial", 2.0)
    lap("initial", 0.25)
    assert printed[2:] == []
    lap("rsfc", 1.0)
    assert printed[2:] == ["initial 2.250 s", "rsfc 1.000 s"]


def test_progress_shows_a_long_stage_so_far(monkeypatch) -> None:
    """Laps summed into one line are shown so far once ``EVERY`` seconds have passed since
    the last line, and the line itself still comes when the stage ends."""
    import logging

    from swarmsync import cli

    progress = cli._Progress(verbose=True)
    printed: list[str] = []

    def line(self, when, text):
        self.shown = when
        printed.append(text)

    monkeypatch.setattr(cli._Progress, "_line", line)
    progress.EVERY = 0.0  # every lap is "long"
    log = logging.getLogger("test.progress")
    for stage, seconds in (("qp_build", 0.25), ("qp_solve", 1.0)):
        progress.emit(log.makeRecord(log.name, logging.DEBUG, __file__, 0, "stage", (), None,
                                     extra={"stage": stage, "seconds": seconds}))
    progress.print_pending()
    assert printed == ["qp_build 0.250 s so far", "qp_build 0.250 s, qp_solve 1.000 s so far",
                       "qp_build 0.250 s, qp_solve 1.000 s"]


def test_the_status_lines_clock_runs_between_records(monkeypatch) -> None:
    """The status line reads its clock as it is drawn: a stage that runs for minutes
    between two records (the assignment of 1,024 drones: nine) does not freeze it."""
    import io
    import logging

    from rich.console import Console

    from swarmsync import cli

    progress = cli._Progress(verbose=False)
    now = [progress.start + 3.0]
    monkeypatch.setattr(cli.time, "perf_counter", lambda: now[0])
    assert progress.__rich__().plain == "planning, 3 s"
    log = logging.getLogger("test.progress")
    progress.emit(log.makeRecord(log.name, logging.DEBUG, __file__, 0, "stage", (), None,
                                 extra={"stage": "search", "seconds": 0.5}))
    now[0] += 540.0  # and no record
    console = Console(file=io.StringIO(), force_terminal=True, width=80)
    console.print(progress)
    assert "planning: search done, 543 s" in console.file.getvalue()
    # an attempt that starts: its number once, then its grid
    progress.emit(log.makeRecord(log.name, logging.INFO, __file__, 0,
                                 "attempt 2: 64 drones, 80 pieces, T = 158.8 s", (), None,
                                 extra={"attempt": 2}))
    assert progress.__rich__().plain == (
        "planning: attempt 2: 64 drones, 80 pieces, T = 158.8 s, 543 s")


def _tiny(tmp_path: Path, zones: str = "[{center: [50, 50], radius: 10}]",
          drones: str = "[{id: A, start: [10, 10]}, {id: B, start: [10, 90]}]",
          extra: str = "") -> Path:
    """A two-goal scenario of 100 m with the given zones and drones (YAML flow text)."""
    path = tmp_path / "tiny.yaml"
    path.write_text(f"bounds: [0, 0, 100, 100]\nzones: {zones}\ndrones: {drones}\n"
                    "goals: [{id: G1, position: [90, 90]}, {id: G2, position: [90, 10]}]\n"
                    + extra)
    return path


def _clean(res: object, code: int) -> str:
    """The output of a run that ended with ``code`` through the CLI's own exit, no traceback."""
    assert res.exit_code == code, res.output  # type: ignore[attr-defined]
    exc = res.exception  # type: ignore[attr-defined]
    assert exc is None or isinstance(exc, SystemExit), repr(exc)
    assert "Traceback" not in res.output  # type: ignore[attr-defined]
    return str(res.output)  # type: ignore[attr-defined]


@pytest.mark.parametrize(("zones", "drones", "key"), [
    ("[]", "[{id: A, start: [10, 10]}, {id: B, start: [10, 90]}]", "min_clearance"),
    ("[{center: [50, 50], radius: 10}]", "[{id: A, start: [10, 10]}]", "min_separation_ratio"),
])
def test_plan_without_zones_or_pairs_writes_null_figures(tmp_path: Path, zones: str,
                                                         drones: str, key: str) -> None:
    # no zone: no clearance; one drone: no separation (JSON has no infinity)
    res = runner.invoke(app, ["plan", str(_tiny(tmp_path, zones, drones)), "-o",
                              str(tmp_path / "o"), "--no-figures"])
    _clean(res, 0)
    stats = json.loads((tmp_path / "o" / "plan.json").read_text())["stats"]
    assert stats[key] is None
    other = "min_separation_ratio" if key == "min_clearance" else "min_clearance"
    assert stats[other] > 0


def test_markup_in_ids_and_paths_is_printed_as_text(tmp_path: Path) -> None:
    scenario = _tiny(tmp_path, drones="[{id: '[/]', start: [10, 10]}, {id: '[b]B', "
                                      "start: [10, 90]}]")
    out = tmp_path / "o[/]"
    text = _clean(runner.invoke(app, ["plan", str(scenario), "-o", str(out),
                                      "--no-figures"]), 0)
    assert "[/]" in text and "[b]B" in text
    text = _clean(runner.invoke(app, ["verify", str(scenario), str(out / "plan.json")]), 0)
    assert "o[/]" in text


def test_unusable_output_paths_exit_2_before_planning(tmp_path: Path) -> None:
    scenario = _tiny(tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for args in (["plan", str(scenario), "-o", str(blocker)],
                 ["plan", str(scenario), "-o", str(blocker / "sub")],
                 ["generate", "-o", str(tmp_path)],
                 ["batch", str(scenario), "-o", str(tmp_path)]):
        text = _clean(runner.invoke(app, args), 2)
        assert "-o" in text, text
    assert not (tmp_path / "results.csv").exists()


def test_a_figure_that_cannot_be_written_keeps_the_plan(tmp_path: Path) -> None:
    out = tmp_path / "o"
    (out / "map.png").mkdir(parents=True)  # a folder where the figure goes
    text = _clean(runner.invoke(app, ["plan", str(_tiny(tmp_path)), "-o", str(out)]), 2)
    assert "figures" in text and "--no-figures" in text
    assert (out / "plan.json").is_file()


@pytest.mark.parametrize(("args", "says"), [
    (["generate", "-o", "scenario.txt"], ".yaml"),
    (["generate", "--seed", "-1", "-o", "s.yaml"], "seed"),
    (["export", "PLAN", "-f", "csv", "--rate", "inf"], "--rate"),
    (["animate", "SCENARIO", "PLAN", "--duration", "inf"], "--duration"),
    (["animate", "SCENARIO", "PLAN", "--duration", "1e9"], "frames"),
    (["batch", "DIR"], "folder"),
])
def test_bad_options_exit_2_naming_the_option(tmp_path: Path, planned: Path, args: list[str],
                                              says: str) -> None:
    given = {"PLAN": str(planned / "plan.json"), "SCENARIO": str(PAPER), "DIR": str(tmp_path)}
    args = [given.get(a, a) for a in args]
    args = [str(tmp_path / a) if a in ("scenario.txt", "s.yaml") else a for a in args]
    assert says in _clean(runner.invoke(app, args), 2)


def test_simulate_refuses_a_plan_of_another_scenario(tmp_path: Path, planned: Path) -> None:
    text = _clean(runner.invoke(app, ["simulate", str(_tiny(tmp_path)),
                                      str(planned / "plan.json"), "-o", str(tmp_path / "o"),
                                      "--no-figures"]), 2)
    assert "is not a plan of" in text and "UAV1" in text
    assert not (tmp_path / "o" / "tracking.json").exists()


def test_simulate_refuses_a_plan_that_starts_elsewhere(tmp_path: Path, planned: Path) -> None:
    doc = json.loads((planned / "plan.json").read_text())
    doc["drones"][0]["pieces"][0]["control_points"][0] = [45.0, 65.0]  # 7 m off its start
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(doc))
    text = _clean(runner.invoke(app, ["simulate", str(PAPER), str(moved), "-o",
                                      str(tmp_path / "o"), "--no-figures"]), 2)
    assert "UAV1 starts at" in text


def test_limits_too_low_for_any_flight_exit_2(tmp_path: Path) -> None:
    # 1e-9 m/s^2 would take ten days to cover 100 m: refused before any program
    scenario = _tiny(tmp_path, extra="limits: {max_acceleration: 1.0e-9}\n")
    text = _clean(runner.invoke(app, ["plan", str(scenario), "-o", str(tmp_path / "o")]), 2)
    assert "limits" in text and "three hours" in text


def test_a_failed_plan_leaves_no_output_folder_behind(tmp_path: Path) -> None:
    # the -o folder is checked by making it (and writing a file) up front, then removed
    out = tmp_path / "new" / "deep"
    _clean(runner.invoke(app, ["plan", str(tmp_path / "missing.yaml"), "-o", str(out)]), 2)
    assert not (tmp_path / "new").exists()


def test_export_names_many_files_by_their_folder(tmp_path: Path, planned: Path) -> None:
    """One file a drone: more than four are named by their folder, the first two and the
    last, on one line; every file is there."""
    out = tmp_path / "cf"
    text = _clean(runner.invoke(app, ["export", str(planned / "plan.json"), "-f",
                                      "crazyswarm", "-o", str(out)]), 0)
    files = sorted(p.name for p in out.iterdir())
    assert len(files) == 5
    assert (f"wrote 5 files in {out}/: {files[0]}, {files[1]}, ..., {files[-1]}"
            in text)


@pytest.mark.parametrize("command", [
    ["export", "PLAN", "-f", "qgc", "--scenario", "OTHER"],
    ["animate", "OTHER", "PLAN"],
])
def test_export_and_animate_refuse_a_plan_of_another_scenario(tmp_path: Path, planned: Path,
                                                              command: list[str]) -> None:
    other = _tiny(tmp_path, extra="origin: {lat: 10.0, lon: 10.0, alt: 0.0}\n")
    given = {"PLAN": str(planned / "plan.json"), "OTHER": str(other)}
    args = [given.get(a, a) for a in command] + ["-o", str(tmp_path / "x.gif")]
    text = _clean(runner.invoke(app, args), 2)
    assert "is not a plan of" in text


def test_animate_refuses_the_tracking_of_other_drones(tmp_path: Path, planned: Path) -> None:
    tracking = tmp_path / "tracking.csv"
    tracking.write_text("t,drone,x,y\n0,Q,40,60\n1,Q,41,61\n")
    text = _clean(runner.invoke(app, ["animate", str(PAPER), str(planned / "plan.json"),
                                      "--tracking", str(tracking), "-o",
                                      str(tmp_path / "a.gif")]), 2)
    assert "tracks other drones" in text and "'Q'" in text


def test_animate_bounds_the_frame_rate(tmp_path: Path, planned: Path) -> None:
    text = _clean(runner.invoke(app, ["animate", str(PAPER), str(planned / "plan.json"),
                                      "--fps", "1000", "-o", str(tmp_path / "a.gif")]), 2)
    assert "--fps" in text


def test_batch_will_not_write_over_a_scenario(tmp_path: Path) -> None:
    scenario = _tiny(tmp_path)
    before = scenario.read_text()
    text = _clean(runner.invoke(app, ["batch", str(scenario), "-o", str(scenario)]), 2)
    assert "scenario files" in text and scenario.read_text() == before


def test_plan_says_when_a_forced_arrival_time_is_lengthened(tmp_path: Path) -> None:
    scenario = _tiny(tmp_path, extra="arrival_time: 9.5\n")  # 98 m at 15 m/s at most
    text = _clean(runner.invoke(app, ["plan", str(scenario), "-o", str(tmp_path / "o"),
                                      "--no-figures"]), 0)
    assert "note: arrival_time 9.5 s is too short" in text


def test_help_texts_keep_their_units_and_paragraphs_read_as_one() -> None:
    from swarmsync import cli

    for command in cli.app.registered_commands:
        assert command.help is not None
        assert all("\n" not in p for p in command.help.split("\n\n")), command.name
    # (wide enough for the help's boxes not to wrap the words looked for)
    res = runner.invoke(app, ["plan", "--help"], terminal_width=200)
    assert res.exit_code == 0
    assert "(large fleets take seconds to minutes); --verbose prints them" in res.output
    assert "many seconds [s]" in res.output
    res = runner.invoke(app, ["batch", "--help"], terminal_width=200)
    assert "Seconds [s] each scenario" in res.output


def test_files_written_get_the_mode_of_an_ordinary_write(tmp_path: Path, planned: Path) -> None:
    """Scenarios, plans, exports and batch tables: a new file is readable as the umask
    allows (not private, as a temporary file is made), a rewritten one keeps its mode."""
    import os
    import stat

    def mode(p: Path) -> int:
        return stat.S_IMODE(p.stat().st_mode)

    old = os.umask(0o022)
    try:
        scenario = tmp_path / "s.yaml"
        _clean(runner.invoke(app, ["generate", "-o", str(scenario)]), 0)
        _clean(runner.invoke(app, ["plan", str(scenario), "-o", str(tmp_path / "p"),
                                   "--no-figures"]), 0)
        _clean(runner.invoke(app, ["export", str(tmp_path / "p" / "plan.json"), "-f", "csv",
                                   "-o", str(tmp_path / "x")]), 0)
        _clean(runner.invoke(app, ["batch", str(scenario), "-o", str(tmp_path / "r.csv"),
                                   "--workers", "1"]), 0)
        written = [scenario, tmp_path / "p" / "plan.json", tmp_path / "x" / "samples.csv",
                   tmp_path / "r.csv"]
        assert [mode(p) for p in written] == [0o644] * 4
        scenario.chmod(0o640)
        _clean(runner.invoke(app, ["generate", "--seed", "1", "-o", str(scenario)]), 0)
        assert mode(scenario) == 0o640
        assert sorted(p.name for p in tmp_path.iterdir()) == ["p", "r.csv", "s.yaml", "x"]
    finally:
        os.umask(old)


def test_batch_table_keeps_its_columns_in_80_columns(tmp_path: Path) -> None:
    """The results table fits an 80-column terminal without cutting a cell ("yes" once
    came out "y…"); a failed row's stage is a column, its reason is in the summary below;
    a batch with no failure has no stage column."""
    enclosed = DATA / "infeasible" / "goal_enclosed.yaml"
    res = runner.invoke(app, ["batch", str(PAPER), str(enclosed), "-o",
                              str(tmp_path / "r.csv"), "--workers", "1"], terminal_width=80)
    text = _clean(res, 0)
    rows = [line for line in text.splitlines() if line.startswith("│")]
    assert len(rows) == 2 and "…" not in "".join(rows)
    assert max(len(line) for line in text.splitlines() if line[:1] in "┏│└") <= 80
    assert "│ yes │" in rows[0] + rows[1] and "│ no  │ search " in rows[0] + rows[1]
    assert "failed at search: 1" in text and "goal G1 is enclosed" in text
    res = runner.invoke(app, ["batch", str(PAPER), "-o", str(tmp_path / "r.csv"),
                              "--workers", "1"], terminal_width=80)
    assert "stage" not in _clean(res, 0)


@pytest.mark.slow
def test_batch_table_with_tracking_fits_80_columns(tmp_path: Path) -> None:
    """With --simulate the table has eight columns: its headers take two lines so that it
    still fits 80 columns, every cell whole (it took 95); with a failed row's stage too."""
    crossing = PAPER.parent / "crossing.yaml"
    res = runner.invoke(app, ["batch", str(PAPER), str(crossing), "-o",
                              str(tmp_path / "r.csv"), "--workers", "1", "--simulate"],
                        terminal_width=80)
    text = _clean(res, 0)
    rows = [line for line in text.splitlines() if line.startswith("│")]
    assert len(rows) == 2 and "…" not in text
    assert max(len(line) for line in text.splitlines() if line[:1] in "┏┃│└") <= 80
    assert "max err" in text and "spread" in text and "│ yes │" in rows[0]
    # a failed row adds its stage: nine columns, which fit without the edges' padding (82)
    enclosed = DATA / "infeasible" / "goal_enclosed.yaml"
    res = runner.invoke(app, ["batch", str(PAPER), str(enclosed), "-o",
                              str(tmp_path / "r.csv"), "--workers", "1", "--simulate"],
                        terminal_width=80)
    text = _clean(res, 0)
    rows = [line for line in text.splitlines() if line.startswith("│")]
    assert len(rows) == 2 and "…" not in text and "│ no  │ search │" in "".join(rows)
    assert max(len(line) for line in text.splitlines() if line[:1] in "┏┃│└") <= 80


def test_a_scenario_and_a_plan_given_the_wrong_way_round_are_named_so(tmp_path: Path,
                                                                     planned: Path) -> None:
    """A plan where a scenario belongs, or a scenario (YAML, or JSON) where a plan does:
    the message says which it is and what to give instead (exit 2)."""
    plan = planned / "plan.json"
    as_json = tmp_path / "paper.json"
    import yaml

    as_json.write_text(json.dumps(yaml.safe_load(PAPER.read_text())))
    text = _clean(runner.invoke(app, ["plan", str(plan), "-o", str(tmp_path / "o")]), 2)
    assert "is a plan (swarmsync.plan/1), not a scenario; give the scenario file" in text
    for scenario in (PAPER, as_json):
        for command in (["verify", str(PAPER), str(scenario)],
                        ["simulate", str(PAPER), str(scenario), "-o", str(tmp_path / "s")]):
            text = _clean(runner.invoke(app, command), 2)
            assert "not a JSON plan (a scenario?)" in text or "is a scenario, not a plan" in text
            assert "the scenario first, then the plan" in text


def test_version_names_the_solvers_that_decide_plans(tmp_path: Path) -> None:
    """``--version``: swarmsync's version and those of the packages whose versions decide
    which of several equal-cost plans comes out (for a bug report), exit 0."""
    from importlib import metadata

    import swarmsync

    text = _clean(runner.invoke(app, ["--version"]), 0)
    assert text.startswith(f"swarmsync {swarmsync.__version__} (Python ")
    for package in ("numpy", "scipy", "highspy", "clarabel"):
        assert f"{package} {metadata.version(package)}" in text
    one = _clean(runner.invoke(app, ["generate", "--drones", "1", "--goals", "1", "--zones",
                                     "0", "-o", str(tmp_path / "s.yaml")]), 0)
    assert "1 drone, 1 goal, 0 zones" in one


def test_help_shows_no_type_after_a_flag() -> None:
    """A flag takes no value: its help row has no ``<bool>`` (Typer 0.29 wrote one after
    every flag, ``--help`` too), while options that take one keep their type."""
    from swarmsync import cli

    for command in [[], *([c.name] for c in cli.app.registered_commands)]:
        res = runner.invoke(app, [*command, "--help"], terminal_width=200)
        assert res.exit_code == 0, command
        assert "<bool>" not in res.output and "--help" in res.output, command
    res = runner.invoke(app, ["plan", "--help"], terminal_width=200)
    assert "--no-figures" in res.output and "<path>" in res.output and "SECONDS" in res.output


def _table_drones(text: str) -> list[str]:
    """The drone ids of a printed table's rows."""
    return [line.split("│")[1].strip() for line in text.splitlines() if line.startswith("│")]


def test_a_large_fleets_table_lists_the_drones_nearest_each_other_and_the_zones(
        tmp_path: Path) -> None:
    """Of more than 20 drones the summary lists 20, in fleet order: taken in turn, the ones
    nearest another drone and nearest a keep-out zone, which the caption says; with
    --all-drones it lists every one, and the least separation and clearance of all are
    among the 20."""
    scenario = tmp_path / "s.yaml"
    _clean(runner.invoke(app, ["generate", "--drones", "24", "--goals", "8", "--zones", "20",
                               "-o", str(scenario)]), 0)
    out = tmp_path / "out"
    short = _clean(runner.invoke(app, ["plan", str(scenario), "-o", str(out), "--no-figures"],
                                 terminal_width=100), 0)
    shown = _table_drones(short)
    assert len(shown) == 20 and shown == sorted(shown)
    assert "20 of 24 drones, nearest each other or a keep-out zone; --all-drones lists all" in short
    full = _clean(runner.invoke(app, ["verify", str(scenario), str(out / "plan.json"),
                                      "--all-drones"], terminal_width=100), 0)
    rows = {line.split("│")[1].strip(): line.split("│") for line in full.splitlines()
            if line.startswith("│")}
    assert len(rows) == 24 and "--all-drones" not in full
    for column in (5, 6):  # min sep, min clear
        least = min(rows, key=lambda d: float(rows[d][column]))
        assert least in shown, column


def test_first_rows_take_each_order_in_turn_and_leave_nan_last() -> None:
    from swarmsync.cli import _TABLE_DRONES, _first_rows

    n, half = _TABLE_DRONES + 5, _TABLE_DRONES // 2
    rising = list(range(n))  # drone 0 first
    falling = [float(n - i) for i in range(n)]
    falling[n - 1] = float("nan")  # would be first, but is unknown: last
    rows, caption = _first_rows([rising, falling], n, "what", False)
    assert rows == sorted({*range(half), *range(n - 2, n - 2 - half, -1)})
    assert n - 1 not in rows
    assert caption == f"{_TABLE_DRONES} of {n} drones, what; --all-drones lists all"
    assert _first_rows([rising], n, "what", True) == (rising, None)
    assert _first_rows([rising], _TABLE_DRONES, "what", False) == (rising[:_TABLE_DRONES], None)


def test_a_plan_found_after_failed_attempts_names_them(monkeypatch, tmp_path: Path) -> None:
    """A plan that the recovery ladder found after failed attempts says so, one line each
    (why a large fleet took the time it did); a first-attempt plan prints no such line."""
    import swarmsync.pipeline as pipeline

    real_each = pipeline._solve_each
    calls: list[int] = []

    def failing_once(prob, opt, log=None, poll=None):
        calls.append(1)
        return (None, [0], False) if len(calls) == 1 else real_each(prob, opt, log, poll)

    text = _clean(runner.invoke(app, ["plan", str(PAPER), "-o", str(tmp_path / "a"),
                                      "--no-figures"]), 0)
    assert "attempts that did not plan" not in text
    monkeypatch.setattr(pipeline, "_solve_each", failing_once)
    text = _clean(runner.invoke(app, ["plan", str(PAPER), "-o", str(tmp_path / "b"),
                                      "--no-figures"]), 0)
    assert "planned after attempts that did not plan (1):" in text
    assert "  1. UAV1 cannot follow the corridors on" in text
    doc = json.loads((tmp_path / "b" / "plan.json").read_text())
    assert len(doc["stats"]["recovery"]) == 1
