"""Errors survive pickling whole: one raised in another process arrives as it was raised."""

from __future__ import annotations

import pickle

import pytest

from swarmsync.animation import TrackingFileError
from swarmsync.batch import BatchSpecError
from swarmsync.errors import (
    InfeasiblePlanError,
    NoPathError,
    PlanFileError,
    ScenarioError,
    SwarmsyncError,
    VerificationError,
    Violation,
)
from swarmsync.export._common import ExportError
from swarmsync.tracking import OptionalDependencyError

ERRORS = [
    InfeasiblePlanError("drones A and B cannot be separated; tried: one; two", stage="joint_qp",
                        constraint="separation", drones=["A", "B"], attempts=["one", "two"],
                        reason="drones A and B cannot be separated"),
    NoPathError("goal G1 is enclosed", goal="G1", zones=["Z1", "Z2"]),
    ScenarioError("must be positive", source="s.yaml", field="zones[0].radius"),
    PlanFileError("times must increase", source="plan.json", field="drones[0]"),
    VerificationError([Violation("separation", "A and B 1.0 m apart", ("A", "B"), 3.0, 2.0)]),
    ExportError("out: is a file"),
    TrackingFileError("no header", source="tracking.csv"),
    BatchSpecError("unknown family", source="--generate"),
    OptionalDependencyError("rotorpy", "rotorpy", "the rotorpy plant"),
]


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_an_error_pickles_whole(error: SwarmsyncError) -> None:
    """Type, message and every attribute come back (Python's own pickling called the
    constructor with the message alone: an InfeasiblePlanError could not be unpickled, a
    ScenarioError came back as "<scenario>: s.yaml: zones[0].radius: ...")."""
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is type(error)
    assert str(again) == str(error) and again.args == error.args
    assert vars(again) == vars(error)
    if isinstance(error, ImportError):
        assert again.msg == error.msg
