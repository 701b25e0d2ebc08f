"""Determinism: the same scenario gives the same plan, byte for byte, across processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

PAPER = Path(__file__).parents[1] / "src" / "swarmsync" / "scenarios" / "crossing.yaml"


def _plan(tmp: Path, hash_seed: str, *extra: str) -> bytes:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed, "MPLBACKEND": "Agg"}
    subprocess.run([sys.executable, "-m", "swarmsync", "plan", str(PAPER), "-o", str(tmp),
                    "--no-figures", *extra], check=True, env=env, capture_output=True)
    return (tmp / "plan.json").read_bytes()


def test_reproducible_plan_files_are_byte_identical_across_processes(tmp_path: Path) -> None:
    a = _plan(tmp_path / "a", "1", "--reproducible")
    b = _plan(tmp_path / "b", "2024", "--reproducible")
    assert a == b
    assert "stage_seconds" not in json.loads(a)["stats"]


def test_default_plan_files_differ_only_in_timings(tmp_path: Path) -> None:
    a = json.loads(_plan(tmp_path / "a", "7"))
    b = json.loads(_plan(tmp_path / "b", "8"))
    assert "stage_seconds" in a["stats"]
    for doc in (a, b):
        del doc["stats"]["stage_seconds"]
    assert a == b
