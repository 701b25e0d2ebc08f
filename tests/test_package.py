"""The package's names: each public one resolves to its module's object, on first use.

``import swarmsync`` loads the errors alone; the rest comes when it is first used, so that
the command line's ``--help`` and ``--version`` do not wait for scipy and the solvers.
"""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import swarmsync


def _python(code: str) -> str:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False, timeout=120)
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_every_public_name_is_its_modules_object() -> None:
    pipeline, plan, scenario, tracking, verify = (
        importlib.import_module(f"swarmsync.{m}")
        for m in ("pipeline", "plan", "scenario", "tracking", "verify"))

    for name in swarmsync.__all__:
        assert getattr(swarmsync, name) is not None, name
    assert swarmsync.plan is pipeline.plan and swarmsync.plan_detailed is pipeline.plan_detailed
    assert swarmsync.load_plan is plan.load_plan and swarmsync.Plan is plan.Plan
    assert swarmsync.load_scenario is scenario.load_scenario
    assert swarmsync.simulate is tracking.simulate and swarmsync.verify_plan is verify.verify_plan
    assert set(swarmsync.__all__) <= set(dir(swarmsync))


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="has no attribute 'plann'"):
        _ = swarmsync.plann  # type: ignore[attr-defined]


def test_importing_the_package_loads_no_numerical_library() -> None:
    out = _python("import sys, swarmsync; "
                  "print(sorted(m for m in ('numpy', 'scipy', 'pydantic', 'clarabel', 'highspy') "
                  "if m in sys.modules))")
    assert out == "[]"


@pytest.mark.parametrize("first", ["import swarmsync.plan",
                                   "from swarmsync.plan import load_plan",
                                   "swarmsync.load_plan",
                                   "swarmsync.Plan",
                                   "swarmsync.plan"])
def test_plan_is_the_planner_whichever_module_comes_first(first: str) -> None:
    """The submodule ``swarmsync.plan`` (the plan file), imported before the planner, does
    not take the name of the function ``swarmsync.plan``."""
    out = _python(f"import swarmsync\n{first}\nimport swarmsync.pipeline as p\n"
                  "sc = swarmsync.packaged_scenario('paper')\n"
                  "print(swarmsync.plan is p.plan, type(swarmsync.plan(sc)).__name__)")
    assert out == "True Plan"
