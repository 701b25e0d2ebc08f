"""swarmsync: cooperative multi-drone trajectory planning with simultaneous arrival.

    import swarmsync as ss
    plan = ss.plan(ss.load_scenario("scenario.yaml"))
    report = ss.verify_plan(scenario, plan)
"""

from swarmsync.bezier import BezierTrajectory
from swarmsync.errors import (
    InfeasiblePlanError,
    NoPathError,
    PlanFileError,
    ScenarioError,
    SwarmsyncError,
    VerificationError,
    Violation,
)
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
