"""Shared fixtures: scenario files and a private Zenoh router for process tests."""

from __future__ import annotations

import inspect
import multiprocessing.process
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from shared.realtime import REALTIME_ENV
from shared.scenario import Scenario, load_scenario
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

FLIGHT_FILES = {
    "test_bench.py", "test_campaign_faults.py", "test_campaign_hostile.py", "test_cflib_backend.py",
    "test_firmware_sitl.py", "test_firmware_failures.py", "test_cli_commands.py", "test_compose_up.py",
    "test_clock_offsets.py", "test_dashboard_browser.py", "test_load.py", "test_multihost.py", "test_radio_link.py",
    "test_realtime.py", "test_ros2_bridge.py", "test_run.py", "test_safety_live.py", "test_scenes.py",
    "test_secure.py"}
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


BROWSER_FILES = {"test_dashboard_browser.py"}
FIRMWARE_FILES = {"test_firmware_sitl.py", "test_firmware_failures.py"}
"""Files that fly the real Crazyflie firmware (``$SWARMPATH_FIRMWARE_SRC``): marked ``firmware`` too."""
CAMPAIGN_FILES = {"test_campaign_faults.py", "test_campaign_hostile.py", "test_load.py", "test_scenes.py"}
"""Files of campaigns: many flights or many offline runs, each a short version of a ``make`` target's."""
PROCESS_FIXTURES = {"router", "lab", "gate_flight", "flight", "flight_over_cflib", "radio_flight", "bus", "small_disk",
                    "exported", "watched_flight"}
PROCESS_WORDS = ("run_cli(", "subprocess", "Popen", "ProcessGroup", "sync_playwright", "run_runs(", "Pool(",
                 "MotionCaptureSource(", "mount")
"""What in a test's source (or a helper of its module that it calls) says it starts a process: a router, a
service, the CLI, the offline pool's workers, libmotioncapture's connect child."""
_HELPER_WORDS: dict[str, tuple[str, ...]] = {}


def _process_words(module: object) -> tuple[str, ...]:
    """``PROCESS_WORDS`` and a call of each function of ``module`` that starts a process, directly or through
    another such function of the module."""
    name = getattr(module, "__name__", "")
    if name not in _HELPER_WORDS:
        words = PROCESS_WORDS
        helpers = {n: inspect.getsource(f) for n, f in vars(module).items()
                   if inspect.isfunction(f) and f.__module__ == name and not n.startswith("test_")}
        grown = True
        while grown:
            found = tuple(f"{n}(" for n, src in helpers.items() if f"{n}(" not in words
                          and any(w in src for w in words))
            words, grown = words + found, bool(found)
        _HELPER_WORDS[name] = words
    return _HELPER_WORDS[name]


def _starts_processes(item: pytest.Item) -> bool:
    if flies(item) or PROCESS_FIXTURES & set(getattr(item, "fixturenames", ())):
        return True
    try:
        source = inspect.getsource(item.obj)  # type: ignore[attr-defined]
    except (AttributeError, OSError, TypeError):
        return True
    return any(word in source for word in _process_words(item.module))  # type: ignore[attr-defined]


def _kind(item: pytest.Item) -> str:
    """``browser``, ``campaign``, ``process`` (starts processes: a router, services, the CLI, a worker pool) or
    ``unit`` (in this process only; the guard below holds it to that)."""
    if item.path.name in BROWSER_FILES:
        return "browser"
    if item.path.name in CAMPAIGN_FILES:
        return "campaign"
    return "process" if _starts_processes(item) else "unit"


SESSION_HOME_ENV = "SWARMPATH_TEST_CACHES"
"""The folder of this test session's caches (set by the session that made it; its pytest-xdist workers inherit it)."""


def pytest_configure(config: pytest.Config) -> None:
    """The suite's caches in a folder of its own, whatever earlier runs left in the home folder: matplotlib's font
    cache (``MPLCONFIGDIR``) and cflib's tables (``XDG_CACHE_HOME``). The font cache is built here, once, before
    any test: building it runs ``fc-list``, a process no unit test may start. On a new user's machine the first
    ``make test`` failed a plot test that way."""
    if os.environ.get(SESSION_HOME_ENV):
        return  # a pytest-xdist worker: its session's folder is set up
    caches = tempfile.mkdtemp(prefix="swarmpath-test-caches-")
    config.stash[_CACHES] = caches
    os.environ.update({SESSION_HOME_ENV: caches, "MPLCONFIGDIR": os.path.join(caches, "matplotlib"),
                       "XDG_CACHE_HOME": os.path.join(caches, "cache")})
    subprocess.run([sys.executable, "-c", "import matplotlib.font_manager"], check=True, timeout=120)


def pytest_unconfigure(config: pytest.Config) -> None:
    caches = config.stash.get(_CACHES, None)
    if caches:
        shutil.rmtree(caches, ignore_errors=True)


_CACHES = pytest.StashKey[str]()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark each test's kind, flights and the timing tests; keep flights on one xdist worker, and put the timing
    tests last: by then the other worker is done (its tests take a third of the flights' time), so they run
    alone."""
    for item in items:
        item.add_marker(getattr(pytest.mark, _kind(item)))
        if item.path.name in FIRMWARE_FILES:
            item.add_marker(pytest.mark.firmware)
        solo = getattr(item, "originalname", item.name) in SOLO
        if solo:
            item.add_marker(pytest.mark.solo)
        if flies(item) or solo:
            item.add_marker(pytest.mark.flight)
            item.add_marker(pytest.mark.xdist_group("flights"))
    items.sort(key=lambda item: item.get_closest_marker("solo") is not None)  # stable: the rest keep their order


class _UnitStartedAProcess(AssertionError):
    pass


@pytest.fixture(autouse=True)
def _unit_tests_start_no_process(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A test marked ``unit`` that starts a process fails, naming it: the marks ``make quick`` picks by stay
    true."""
    if request.node.get_closest_marker("unit") is None:
        return

    def refuse(*_args: object, **_kwargs: object) -> None:
        raise _UnitStartedAProcess(f"{request.node.nodeid} starts a process: add what says so to PROCESS_WORDS "
                                   "or PROCESS_FIXTURES in tests/conftest.py")

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)


GATE = SCENARIOS / "gate.yaml"


def gate_scenario() -> Scenario:
    """The gate, loaded afresh (the scenario most tests fly)."""
    return load_scenario(GATE)


@pytest.fixture
def gate_path() -> Path:
    return GATE


ROUTER_STOP_S = 10.0
"""How long the test's router may take to close on SIGTERM [s]. It runs at normal priority beside a flight in the
real-time class on the other worker, which can leave it a few percent of a core: it once took more than 3 s (a
fresh-clone run, test_dashboard_hardening, 2026-12-24) and was killed, though it was closing as told."""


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
        codes = procs.stop(timeout_s=ROUTER_STOP_S)
    assert codes == {"router": 0}, f"router did not exit cleanly on SIGTERM: {codes}"


def run_cli(*args: str, timeout: float = 60, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``python -m swarmpath ARGS`` from the repo root, capturing output (``env``: more environment)."""
    return subprocess.run([sys.executable, "-m", "swarmpath", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
