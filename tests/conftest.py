"""Shared fixtures: scenario files and a private Zenoh router for process tests."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from shared.realtime import REALTIME_ENV
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

FLIGHT_FILES = {
    "test_bench.py", "test_campaign_faults.py", "test_campaign_hostile.py", "test_cflib_backend.py",
    "test_cli_commands.py", "test_clock_offsets.py", "test_dashboard_browser.py", "test_load.py",
    "test_multihost.py", "test_realtime.py", "test_run.py", "test_scenes.py", "test_secure.py"}
"""Files whose tests fly the live stack (``swarmpath run`` or its services on a router): marked ``flight``.
``make test`` runs them one at a time on one pytest-xdist worker (two flights at once would share this
machine's two cores), the other tests beside them on the other worker; ``make quick`` leaves them out."""
SOLO = {
    "test_three_pages_watch_fifty_drones_for_a_whole_mission_and_see_fresh_poses",
    "test_bench_flies_four_drones_and_reports_latency_losses_cpu_and_a_page",
    "test_the_gate_holds_beside_a_sweep_on_every_core_and_the_load_is_gone_after"}
"""Tests whose figures are the machine's timing under a load of their own choosing: marked ``solo``, run by
``make test`` last, alone."""


@pytest.fixture(autouse=True)
def _real_time_class_for_flights_only(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A test that does not fly runs its services at normal priority (shared/realtime.py): beside a flight on
    the other worker, they are the workstation's other work, not a second flight stack in the real-time class."""
    if request.node.get_closest_marker("flight") is None and request.node.get_closest_marker("solo") is None:
        monkeypatch.setenv(REALTIME_ENV, "off")


OFFLINE_IN_FLIGHT_FILES = {"test_scenes.py": "test_swarmpath_run_"}
"""In these files only the tests whose names start so fly; the others are offline (CPU-bound, no services)."""


def flies(item: pytest.Item) -> bool:
    name = item.path.name
    if name not in FLIGHT_FILES:
        return False
    prefix = OFFLINE_IN_FLIGHT_FILES.get(name)
    return prefix is None or item.name.startswith(prefix)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark flights and the timing tests, keep them on one xdist worker, and put the timing tests last: by
    then the other worker is done (its tests take a third of the flights' time), so they run alone."""
    for item in items:
        solo = getattr(item, "originalname", item.name) in SOLO
        if solo:
            item.add_marker(pytest.mark.solo)
        if flies(item) or solo:
            item.add_marker(pytest.mark.flight)
            item.add_marker(pytest.mark.xdist_group("flights"))
    items.sort(key=lambda item: item.get_closest_marker("solo") is not None)  # stable: the rest keep their order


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
