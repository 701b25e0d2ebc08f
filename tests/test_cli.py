"""The command line: exit codes of DESIGN.md, one-line errors, files written atomically."""

from __future__ import annotations

import json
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
