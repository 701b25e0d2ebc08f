"""Shared fixtures: the packaged paper scenario and its plan (planned once per session)."""

from __future__ import annotations

import pytest

import swarmsync as ss


@pytest.fixture(scope="session")
def paper() -> ss.Scenario:
    return ss.packaged_scenario("paper")


@pytest.fixture(scope="session")
def paper_result(paper: ss.Scenario) -> ss.PlanResult:
    return ss.plan_detailed(paper)
