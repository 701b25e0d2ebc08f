"""swarmsync: cooperative multi-drone trajectory planning with simultaneous arrival.

    import swarmsync as ss
    plan = ss.plan(ss.load_scenario("scenario.yaml"))
    report = ss.verify_plan(scenario, plan)
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from swarmsync.errors import (
    InfeasiblePlanError,
    NoPathError,
    PlanFileError,
    ScenarioError,
    SwarmsyncError,
    VerificationError,
    Violation,
)

if TYPE_CHECKING:
    from swarmsync.bezier import BezierTrajectory
    from swarmsync.pipeline import PlannerOptions, PlanResult, plan, plan_detailed
    from swarmsync.plan import DronePlan, Plan, load_plan, save_plan
    from swarmsync.scenario import (
        Scenario,
        load_scenario,
        packaged_scenario,
        packaged_scenarios,
        parse_scenario,
    )
    from swarmsync.tracking import MpcOptions, TrackResult, simulate, write_tracking
    from swarmsync.verify import VerifyOptions, VerifyReport, verify_plan

__version__ = "0.1.0"

__all__ = [
    "BezierTrajectory",
    "DronePlan",
    "InfeasiblePlanError",
    "MpcOptions",
    "NoPathError",
    "Plan",
    "PlanFileError",
    "PlanResult",
    "PlannerOptions",
    "Scenario",
    "ScenarioError",
    "SwarmsyncError",
    "TrackResult",
    "VerificationError",
    "VerifyOptions",
    "VerifyReport",
    "Violation",
    "__version__",
    "load_plan",
    "load_scenario",
    "packaged_scenario",
    "packaged_scenarios",
    "parse_scenario",
    "plan",
    "plan_detailed",
    "save_plan",
    "simulate",
    "verify_plan",
    "write_tracking",
]

#: Where each public name that is not an error lives: imported on first use (PEP 562), so
#: that ``import swarmsync.errors``, the command line's ``--help`` and ``--version`` and the
#: light commands do not load scipy, pydantic and the solvers (0.6-0.9 s).
_LAZY = {
    "BezierTrajectory": "bezier",
    "PlannerOptions": "pipeline", "PlanResult": "pipeline", "plan": "pipeline",
    "plan_detailed": "pipeline",
    "DronePlan": "plan", "Plan": "plan", "load_plan": "plan", "save_plan": "plan",
    "Scenario": "scenario", "load_scenario": "scenario", "packaged_scenario": "scenario",
    "packaged_scenarios": "scenario", "parse_scenario": "scenario",
    "MpcOptions": "tracking", "TrackResult": "tracking", "simulate": "tracking",
    "write_tracking": "tracking",
    "VerifyOptions": "verify", "VerifyReport": "verify", "verify_plan": "verify",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'swarmsync' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


class _Package(types.ModuleType):
    """The package's module: the submodule ``swarmsync.plan`` (the plan file), imported
    after this, is bound to the package's attribute of its name by the import system, and
    would hide the function :func:`plan`.  With every name imported here at once that never
    happened (the submodule came first and the function after it)."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "plan" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
