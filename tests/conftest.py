"""Shared fixtures: scenario files and a private Zenoh router for process tests."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarmpath.processes import ProcessGroup, free_port
from swarmpath.router import READY_LINE

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"


@pytest.fixture
def gate_path() -> Path:
    return SCENARIOS / "gate.yaml"


@pytest.fixture
def router() -> Iterator[str]:
    """A Zenoh router on a free loopback port, stopped after the test; yields its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs = ProcessGroup()
    child = procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", endpoint],
                        ready_prefix=READY_LINE)
    try:
        procs.wait_ready_line(child, 20)
        yield endpoint
    finally:
        codes = procs.stop()
    assert codes == {"router": 0}, f"router did not exit cleanly on SIGTERM: {codes}"


def run_cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """Run ``python -m swarmpath ARGS`` from the repo root, capturing output."""
    return subprocess.run([sys.executable, "-m", "swarmpath", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONUNBUFFERED": "1"})
