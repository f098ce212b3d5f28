"""Shorter missions for tests that need a flight, not the whole course."""

from __future__ import annotations

from pathlib import Path

import yaml

from tests.conftest import SCENARIOS

GATE = SCENARIOS / "gate.yaml"
SHORT_GOAL = [-1.5, 0.6]
"""A third of the way from the gate's start to its goal, on the same heading (so the same start slots), before
the gate: a mission of about 4 s instead of 15."""


def short_course(tmp: Path) -> Path:
    """The gate's course stopped before the gate, written into ``tmp``; its path."""
    course = yaml.safe_load(GATE.read_text())
    course["goal"] = SHORT_GOAL
    path = tmp / "short-gate.yaml"
    path.write_text(yaml.safe_dump(course))
    return path
