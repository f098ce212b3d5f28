"""Offline runs over worker processes: the same results as one batch, and no worker left behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swarmpath.offline import pool as offline_pool
from swarmpath.offline.pool import MIN_RUNS_PER_WORKER, WorkerFailed, run_runs, worker_count
from swarmpath.offline.runner import OfflineBatch
from swarmpath.scenes.forest import forest_scenario
from tests.conftest import ROOT


def _children(pid: int) -> set[int]:
    """PIDs of ``pid``'s live children."""
    try:
        return {int(c) for task in Path(f"/proc/{pid}/task").iterdir() for c in (task / "children").read_text().split()}
    except OSError:
        return set()


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _workers() -> set[int]:
    """PIDs of live offline workers: forked from this process (its own command line), or by its fork server."""
    me = os.getpid()
    direct = _children(me)
    forked = {pid for pid in direct if _cmdline(pid) == _cmdline(me)}
    served = {pid for server in direct if b"forkserver" in _cmdline(server) for pid in _children(server)}
    return forked | served


def test_runs_split_over_workers_give_the_same_results_to_the_bit_as_one_batch() -> None:
    """In this process (Zenoh loaded, threads running): the workers come from the fork server."""
    assert offline_pool._context().get_start_method() == "forkserver"
    scenarios = [forest_scenario(seed, 6 + seed % 5) for seed in range(9)]  # 9 runs: parts of 5 and 4
    split = run_runs(scenarios, jobs=2)
    together = OfflineBatch(scenarios).run()
    assert [r.scenario.name for r in split] == [s.name for s in scenarios]
    for a, b in zip(split, together, strict=True):
        assert np.array_equal(a.trajectories.positions, b.trajectories.positions), a.scenario.name
        assert a.summary == b.summary
    assert not _workers()


FORKED_CHECK = """
import json, numpy as np
from swarmpath.offline import pool as offline_pool
from swarmpath.scenes.forest import forest_scenario
from swarmpath.offline.runner import OfflineBatch
scenarios = [forest_scenario(seed, 6 + seed % 5) for seed in range(6)]
split, together = offline_pool.run_runs(scenarios, jobs=2), OfflineBatch(scenarios).run()
print(json.dumps({"start": offline_pool._context().get_start_method(),
                  "same": all(np.array_equal(a.trajectories.positions, b.trajectories.positions)
                              and a.summary == b.summary for a, b in zip(split, together, strict=True))}))
"""


def test_a_process_without_threads_forks_its_workers_with_the_same_results() -> None:
    """As ``swarmpath sweep`` runs: a fresh process, no Zenoh, no thread of its own."""
    out = subprocess.run([sys.executable, "-c", FORKED_CHECK], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == {"start": "fork", "same": True}


def test_small_batches_stay_in_this_process_unless_workers_are_asked_for() -> None:
    cores = len(os.sched_getaffinity(0))
    assert worker_count(MIN_RUNS_PER_WORKER * 2 - 1) == 1
    assert worker_count(MIN_RUNS_PER_WORKER * 2) == min(2, cores)
    assert worker_count(MIN_RUNS_PER_WORKER * 100) == cores
    assert worker_count(9, jobs=2) == 2
    assert worker_count(3, jobs=8) == 3
    assert worker_count(100, jobs=1) == 1
    assert worker_count(100, jobs=0) == 1


def test_a_worker_killed_mid_run_is_named_and_the_others_are_stopped() -> None:
    scenarios = [forest_scenario(seed, 8) for seed in range(2 * MIN_RUNS_PER_WORKER)]
    outcome: dict[str, BaseException | object] = {}

    def fly() -> None:
        try:
            outcome["result"] = run_runs(scenarios, jobs=2)
        except BaseException as exc:
            outcome["error"] = exc

    runner = threading.Thread(target=fly)
    runner.start()
    deadline = time.monotonic() + 30.0
    while len(_workers()) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    victims = sorted(_workers())
    assert len(victims) == 2, "the two workers never started"
    os.kill(victims[0], signal.SIGKILL)
    runner.join(60.0)
    assert not runner.is_alive()
    error = outcome.get("error")
    assert isinstance(error, WorkerFailed), outcome
    assert "died (exit code -9)" in str(error)
    assert not _workers(), "a worker outlived the failure"


def test_a_bad_argument_fails_in_the_caller_before_any_worker_starts() -> None:
    with pytest.raises(ValueError, match="unknown method"):
        run_runs([forest_scenario(seed, 6) for seed in range(8)], method="nope", jobs=2)
    assert not _workers()


REAP_PROBE = """
import os, threading, time
from shared.scenario import load_scenario
from swarmpath.offline.pool import run_runs
threading.Thread(target=time.sleep, args=(30,), daemon=True).start()  # a thread: the pool takes a fork server
scenario = load_scenario("scenarios/gate.yaml")
run_runs([scenario, scenario], jobs=2)
print(" ".join(str(p) for p in sorted({int(c) for t in os.listdir("/proc/self/task")
                                      for c in open(f"/proc/self/task/{t}/children").read().split()})))
"""


def test_a_pool_with_a_fork_server_leaves_no_helper_process_not_even_a_zombie() -> None:
    result = subprocess.run([sys.executable, "-c", REAP_PROBE], cwd=ROOT, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    helpers = [int(p) for p in result.stdout.split()]
    assert helpers, "the fork server and its resource tracker run while the process lives"
    deadline = time.monotonic() + 5
    while (left := [p for p in helpers if Path(f"/proc/{p}").exists()]) and time.monotonic() < deadline:
        time.sleep(0.1)
    states = {p: (Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]) for p in left
              if Path(f"/proc/{p}/stat").exists()}
    assert not states, f"left behind (Z: a zombie): {states}"
