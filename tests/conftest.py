"""Shared fixtures: the packaged paper scenario and its plan (planned once per session), and
the Hypothesis profile.

The property tests draw the same examples on every run (``derandomize``: seeded by each
test), so ``make test`` and CI pass or fail alike; ``HYPOTHESIS_PROFILE=explore`` draws new
ones, to look for failures (a failure found there becomes an ``@example``).
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

import swarmsync as ss

settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture(scope="session")
def paper() -> ss.Scenario:
    return ss.packaged_scenario("paper")


@pytest.fixture(scope="session")
def paper_result(paper: ss.Scenario) -> ss.PlanResult:
    return ss.plan_detailed(paper)
