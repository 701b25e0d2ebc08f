"""Batch runs: pure tasks that never raise, and equal tables from every executor."""

from __future__ import annotations

import csv
import math
import pickle
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from swarmsync import batch as bt
from swarmsync.cli import app
from swarmsync.errors import ScenarioError
from swarmsync.scenario import load_scenario

DATA = Path(__file__).parent / "data"
PAPER = Path(__file__).parents[1] / "src" / "swarmsync" / "scenarios" / "paper.yaml"
INFEASIBLE = sorted((DATA / "infeasible").glob("*.yaml"))

# Six small generated scenarios over every family (each plans in well under a second).
SIX = [bt.GeneratorSpec(f, 3, 2, 6, s) for f, s in
       (("open", 0), ("open", 1), ("swap", 0), ("ring", 0), ("dense", 0), ("dense", 1))]


def _table(results: Sequence[bt.BatchResult]) -> list[dict[str, Any]]:
    """The results table without its timing columns, in (scenario, seed) order."""
    return [{k: v for k, v in r.row().items() if k not in bt.TIMING_COLUMNS}
            for r in bt.sort_results(results)]


# -- run_task ------------------------------------------------------------------------------------


def test_run_task_plans_the_packaged_paper_scenario() -> None:
    sc = load_scenario(PAPER)
    r = bt.run_task(bt.BatchTask(str(PAPER)))
    assert r.success, r.reason
    assert (r.scenario, r.stage, r.reason) == (sc.name, "", "")
    assert (r.drones, r.goals, r.zones) == (len(sc.drones), len(sc.goals), len(sc.zones))
    assert r.family is None and r.seed is None
    # A verified plan keeps every pair apart and every drone out of every zone.
    assert r.min_separation_ratio is not None and r.min_separation_ratio >= 1.0
    assert r.min_clearance is not None and r.min_clearance >= 0.0
    assert r.arrival_time is not None and r.arrival_time > 0.0
    assert set(r.stage_seconds) == set(bt.STAGES)
    assert r.plan_seconds is not None
    assert r.plan_seconds >= sum(r.stage_seconds.values()) * 0.99


@pytest.mark.parametrize("path", INFEASIBLE, ids=lambda p: p.stem)
def test_run_task_reports_an_infeasible_scenario_as_a_failed_row(path: Path) -> None:
    r = bt.run_task(bt.BatchTask(str(path)))
    assert not r.success
    assert r.stage in ("search", "assignment", "initial", "joint_qp")
    assert re.search(r"\bZ\d+\b", r.reason), r.reason  # names the blocking zones
    assert "\n" not in r.reason
    assert r.drones is not None  # it loaded
    assert r.plan_seconds is not None and r.arrival_time is None


def test_rows_of_two_files_of_one_name_are_told_apart_by_their_source(tmp_path: Path) -> None:
    text = PAPER.read_text()
    paths = []
    for where in ("b", "a"):
        (tmp_path / where).mkdir()
        paths.append(tmp_path / where / "s.yaml")
        paths[-1].write_text(text)
    rows = _table([bt.run_task(t) for t in bt.file_tasks(paths)])
    assert rows[0]["scenario"] == rows[1]["scenario"]
    assert [r["source"] for r in rows] == [str(paths[1]), str(paths[0])]  # a/ before b/
    assert bt.run_task(bt.BatchTask(SIX[0])).source is None  # generated: family and seed


@pytest.mark.parametrize("name", ["empty.yaml", "binary_nul.yaml", "bounds_inverted.yaml",
                                  "missing.yaml"])
def test_run_task_reports_a_bad_file_at_stage_input(name: str) -> None:
    path = DATA / "bad" / name
    r = bt.run_task(bt.BatchTask(str(path)))
    assert (r.success, r.stage, r.scenario) == (False, "input", path.stem)
    assert str(path) in r.reason and "\n" not in r.reason
    assert r.drones is None and r.plan_seconds is None


def test_run_task_reports_bad_generator_arguments_at_stage_input() -> None:
    r = bt.run_task(bt.BatchTask(bt.GeneratorSpec("open", 0, 1, 0, 0)))
    assert (r.success, r.stage, r.family, r.seed) == (False, "input", "open", 0)
    assert "drones" in r.reason


def test_run_task_turns_a_bug_into_an_internal_error_row(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*_: Any) -> None:
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr("swarmsync.pipeline.plan_detailed", broken)
    r = bt.run_task(bt.BatchTask(SIX[0]))
    assert (r.success, r.stage) == (False, "plan")
    assert r.reason == "internal error: RuntimeError: boom; second line"


def test_run_task_simulates_when_asked() -> None:
    r = bt.run_task(bt.BatchTask(bt.GeneratorSpec("open", 2, 1, 2, 0), simulate=True))
    assert r.success and r.simulated, r.reason
    # MPC on the integrator tracks a verified plan to centimetres, arriving together.
    assert r.arrival_spread is not None and r.arrival_spread < 0.05
    assert r.max_position_error is not None and r.max_position_error < 0.5
    assert set(bt.SIMULATION_COLUMNS) <= set(r.row())


def test_tasks_and_results_pickle() -> None:
    task = bt.BatchTask(SIX[0], simulate=True)
    assert pickle.loads(pickle.dumps(task)) == task
    r = bt.run_task(bt.BatchTask(str(DATA / "bad" / "empty.yaml")))
    assert pickle.loads(pickle.dumps(r)) == r


# -- specs ---------------------------------------------------------------------------------------


def test_generator_spec_expands_to_seeds() -> None:
    assert bt.parse_generator_spec("ring:3") == [bt.GeneratorSpec("ring", 5, 3, 14, s)
                                                 for s in range(3)]
    tasks = bt.generator_tasks("dense:2:8:4:20", simulate=True)
    assert [t.source for t in tasks] == [bt.GeneratorSpec("dense", 8, 4, 20, s)
                                         for s in range(2)]
    assert all(t.simulate for t in tasks)


@pytest.mark.parametrize("spec", ["open", "open:", "forest:3", "open:x", "open:0", "open:2:5:3",
                                  "open:2:0:3:4", "open:2:5:3:-1", "open:2:5:3:4:9"])
def test_bad_generator_specs_are_input_errors(spec: str) -> None:
    with pytest.raises(bt.BatchSpecError) as info:
        bt.parse_generator_spec(spec)
    assert isinstance(info.value, ScenarioError)  # so the CLI exits 2
    assert str(info.value).startswith("--generate: ")


def test_executor_specs() -> None:
    assert bt.parse_executor_spec("local") == bt.ExecutorSpec("local")
    assert bt.parse_executor_spec("dask") == bt.ExecutorSpec("dask")
    assert bt.parse_executor_spec("dask://10.0.0.5:8786") == bt.ExecutorSpec(
        "dask", "tcp://10.0.0.5:8786")
    assert bt.parse_executor_spec("ray") == bt.ExecutorSpec("ray")
    assert bt.parse_executor_spec("ray://head:10001") == bt.ExecutorSpec("ray", "ray://head:10001")
    for bad in ("", "threads", "dask://", "dask://host", "dask://host:port", "dask://:8786",
                "ray://", "spark://x:1"):
        with pytest.raises(bt.BatchSpecError, match="--executor"):
            bt.parse_executor_spec(bad)


@pytest.mark.parametrize(("spec", "module"), [("dask", "distributed"), ("ray", "ray")])
def test_a_missing_backend_is_a_clear_error(spec: str, module: str,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # makes ``import module`` fail
    with pytest.raises(bt.BatchSpecError, match=f"pip install .*{module}"), \
            bt.make_executor(spec, 1):
        pass


# -- run_batch -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def local_results() -> list[bt.BatchResult]:
    seen: list[tuple[int, int]] = []
    tasks = [bt.BatchTask(s) for s in SIX]
    with bt.make_executor("local", 2) as ex:
        results = bt.run_batch(tasks, ex, progress=lambda d, n, _: seen.append((d, n)))
    assert seen == [(k, len(SIX)) for k in range(1, len(SIX) + 1)]
    return results


def test_run_batch_on_a_process_pool(local_results: list[bt.BatchResult]) -> None:
    assert [r.scenario for r in local_results] == [s.name for s in SIX]  # task order
    assert all(r.success for r in local_results), [r.reason for r in local_results]
    assert all(r.min_separation_ratio is not None and r.min_separation_ratio >= 1.0
               for r in local_results)
    # Equal to running the same tasks in this process: the task is pure.
    assert _table(local_results[:1]) == _table([bt.run_task(bt.BatchTask(SIX[0]))])


class _DeadWorkers(Executor):
    """An executor whose every worker dies: each future holds an exception."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        fut: Future[Any] = Future()
        fut.set_exception(BrokenPipeError("worker vanished"))
        return fut


def test_run_batch_reports_a_dead_worker_as_a_row() -> None:
    results = bt.run_batch([bt.BatchTask(SIX[0]), bt.BatchTask(str(PAPER))], _DeadWorkers())
    assert [(r.success, r.stage) for r in results] == [(False, "worker")] * 2
    assert results[0].reason == "worker failed: internal error: BrokenPipeError: worker vanished"
    assert (results[0].family, results[0].seed, results[1].scenario) == ("open", 0, "paper")


def test_run_batch_of_nothing() -> None:
    assert bt.run_batch([]) == []


def test_a_local_dask_cluster_gives_the_same_table(
        local_results: list[bt.BatchResult]) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        results = bt.run_batch([bt.BatchTask(s) for s in SIX], client.get_executor())
    assert _table(results) == _table(local_results)


@pytest.fixture()
def local_ray() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    try:
        yield ray
    finally:
        ray.shutdown()


def test_ray_gives_the_same_table(local_results: list[bt.BatchResult], local_ray: Any) -> None:
    with bt.make_executor("ray", 2) as ex:  # reuses the running instance
        results = bt.run_batch([bt.BatchTask(s) for s in SIX], ex)
    assert local_ray.is_initialized()  # not ours to shut down
    assert _table(results) == _table(local_results)


@pytest.mark.slow
def test_200_scenarios_give_equal_tables_locally_and_on_dask(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    tasks = [t for fam in ("open", "swap", "ring", "dense")
             for t in bt.generator_tasks(f"{fam}:50")]
    with bt.make_executor("local", 2) as ex:
        local = bt.run_batch(tasks, ex)
    with bt.make_executor("dask", 2) as ex:
        dask = bt.run_batch(tasks, ex)
    assert len(local) == len(dask) == 200
    assert _table(local) == _table(dask)
    summary = bt.summarise(local)
    assert summary.success_rate >= 0.9, summary.lines()
    assert summary.worst_separation is not None and summary.worst_separation[1] >= 1.0
    # Sorted files are equal line by line once the timing columns are dropped.
    files = [bt.write_results_csv(rs, tmp_path / f"{k}.csv") for k, rs in
             (("local", local), ("dask", dask))]
    tables = [[{k: v for k, v in row.items() if k not in bt.TIMING_COLUMNS}
               for row in csv.DictReader(f.open())] for f in files]
    assert tables[0] == tables[1]


# -- tables and summaries ------------------------------------------------------------------------


def _result(name: str, seed: int | None = None, **kw: Any) -> bt.BatchResult:
    return bt.BatchResult(scenario=name, seed=seed, **kw)


def test_results_csv_is_sorted_and_written_atomically(tmp_path: Path) -> None:
    rs = [_result("open-s10", 10, success=True, min_clearance=math.inf, plan_seconds=0.5),
          _result("open-s2", 2, success=True, stage_seconds={"roadmap": 0.25}),
          _result("bad", None, stage="input", reason="bad: file is empty, fix it")]
    path = bt.write_results_csv(rs, tmp_path / "out" / "results.csv")
    assert [p.name for p in path.parent.iterdir()] == ["results.csv"]  # no temporary left
    rows = list(csv.DictReader(path.open()))
    assert list(rows[0]) == list(bt.RESULT_COLUMNS)
    assert [r["scenario"] for r in rows] == ["bad", "open-s2", "open-s10"]
    assert rows[0]["reason"] == "bad: file is empty, fix it" and rows[0]["seed"] == ""
    assert rows[1]["roadmap_seconds"] == "0.25" and rows[1]["success"] == "True"
    assert rows[2]["min_clearance"] == "inf"
    sim = bt.write_results_csv([_result("a", simulated=True, arrival_spread=0.1)],
                               tmp_path / "sim.csv")
    assert list(next(csv.DictReader(sim.open()))) == [*bt.RESULT_COLUMNS,
                                                      *bt.SIMULATION_COLUMNS]


def test_summary_groups_failures_by_stage() -> None:
    rs = [_result(f"ok{k}", k, success=True, min_separation_ratio=1.0 + k, min_clearance=k - 1.0,
                  plan_seconds=float(k)) for k in range(1, 21)]
    rs += [_result("x", stage="search", reason="walled in by Z1", plan_seconds=0.5),
           _result("y", stage="search", reason="walled in by Z2", plan_seconds=0.5),
           _result("z", stage="input", reason="file not found")]
    s = bt.summarise(rs)
    assert (s.total, s.succeeded) == (23, 20)
    assert s.success_rate == pytest.approx(20 / 23)
    assert s.failures == {"input": (("z", "file not found"),),
                          "search": (("x", "walled in by Z1"), ("y", "walled in by Z2"))}
    assert s.worst_separation == ("ok1", 2.0) and s.worst_clearance == ("ok1", 0.0)
    assert s.worst_arrival_spread is None
    assert s.median_plan_seconds == pytest.approx(9.5)  # 22 planned: 0.5, 0.5, 1 .. 20
    assert s.p95_plan_seconds is not None and 18.0 < s.p95_plan_seconds <= 20.0
    text = "\n".join(s.lines())
    assert "success 20/23 (87.0 %)" in text and "failed at search: 2" in text


# -- the command line ----------------------------------------------------------------------------

runner = CliRunner()


def test_cli_batch_writes_a_sorted_table_and_exits_0_with_failures(tmp_path: Path) -> None:
    out = tmp_path / "results.csv"
    res = runner.invoke(app, ["batch", str(PAPER), str(INFEASIBLE[0]), "--generate",
                              "open:2:3:2:4", "--workers", "2", "-o", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    assert [r["scenario"] for r in rows] == sorted(r["scenario"] for r in rows)
    assert {r["scenario"]: r["success"] for r in rows} == {
        "open-3d2g4z-s0": "True", "open-3d2g4z-s1": "True", "paper-800": "True",
        load_scenario(INFEASIBLE[0]).name: "False"}
    assert "success 3/4" in res.output and "failed at search: 1" in res.output


@pytest.mark.parametrize("args", [
    [str(PAPER), "--executor", "spark"],
    [str(PAPER), "--executor", "dask://nowhere"],
    ["--generate", "open:many"],
    [str(PAPER), str(DATA / "missing.yaml")],
    [],
], ids=["executor", "dask-address", "generate", "missing-file", "nothing"])
def test_cli_batch_exits_2_on_bad_arguments(args: list[str], tmp_path: Path) -> None:
    res = runner.invoke(app, ["batch", *args, "-o", str(tmp_path / "r.csv")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "r.csv").exists()
