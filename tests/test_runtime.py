"""The service runtime with real processes over a real router: readiness, status, bad input, shutdown."""

from __future__ import annotations

import sys
import threading
import time

import msgpack
import pytest

from shared import messages as m
from swarmpath.live.processes import ProcessGroup
from tests.conftest import ROOT
from tests.support.zenoh_helpers import Liveliness, open_session, query_status, wait_until


def test_planner_ready_status_bad_input_and_clean_shutdown(router: str, gate_path) -> None:
    procs = ProcessGroup()
    with open_session(router) as session:
        live = Liveliness(session)
        leader: list[m.LeaderState] = []
        arrived = threading.Event()

        def on_leader(sample) -> None:
            leader.append(m.decode(m.LeaderState, sample.payload.to_bytes()))
            arrived.set()

        sub = session.declare_subscriber("swarm/leader/state", on_leader)
        child = procs.start("planner", [sys.executable, "-m", "services.planner", "--connect", router,
                                        "--scenario", str(gate_path)])
        try:
            assert live.wait("swarm/alive/planner/main"), "planner never declared its liveliness token"
            assert wait_until(lambda: len(leader) > 5, poll=arrived)
            assert leader[-1].phase == "idle"
            seqs = [msg.seq for msg in leader]
            assert seqs == sorted(seqs)

            session.put("swarm/cmd", b"\xc1 definitely not msgpack")
            session.put("swarm/cmd", msgpack.packb({"v": 1, "stamp_ns": 0, "seq": 0, "command": "fly!",
                                                    "drones": []}))
            assert wait_until(lambda: query_status(session, "swarm/svc/planner/main/status").bad_inputs == 2)
            assert child.proc.poll() is None, "a bad message must not kill the service"

            good = m.Command(stamp_ns=time.time_ns(), seq=1, command="start", drones=())
            session.put("swarm/cmd", m.encode(good))
            assert wait_until(lambda: leader[-1].phase == "running", poll=arrived)
            status = query_status(session, "swarm/svc/planner/main/status")
            assert status.msgs_in == 1 and status.msgs_out > 5 and status.uptime_s > 0

            child.proc.terminate()
            started = time.monotonic()
            assert child.proc.wait(timeout=5) == 0
            elapsed = time.monotonic() - started
            assert elapsed < 2.0, f"took {elapsed:.2f} s to stop after SIGTERM (spec: 1 s)"
            assert live.wait("swarm/alive/planner/main", present=False, timeout_s=5)
        finally:
            sub.undeclare()
            procs.stop()


def test_bad_flags_exit_2_with_one_line(gate_path) -> None:
    import subprocess

    result = subprocess.run([sys.executable, "-m", "services.follower", "--scenario", str(gate_path),
                             "--zenoh-config", "/nonexistent.json5"], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].endswith("/nonexistent.json5: no such Zenoh config file")
    assert "Traceback" not in result.stderr


STALLING_SERVICE = """
import sys, threading
from shared.runtime import run_service, service_parser

class HangsOnUndeclare:
    def undeclare(self):
        threading.Event().wait()  # a declared entity whose undeclare never returns

class StallingNode:
    def __init__(self, ctx):
        self.ctx = ctx
        ctx.track(HangsOnUndeclare())

    def run(self):
        self.ctx.stop.wait()

args = service_parser("stalls", scenario_required=False).parse_args(sys.argv[1:])
sys.exit(run_service("stalls", args, StallingNode))
"""


def test_a_shutdown_that_hangs_names_where_and_is_bounded(router: str) -> None:
    """A service whose shutdown stalls (here: an undeclare that never returns) is not left running: past
    SHUTDOWN_LIMIT_S it writes every thread's stack to stderr and exits with code 1."""
    import subprocess

    from shared.runtime import SHUTDOWN_LIMIT_S

    with open_session(router) as session:
        live = Liveliness(session)
        proc = subprocess.Popen([sys.executable, "-c", STALLING_SERVICE, "--connect", router],
                                stderr=subprocess.PIPE, text=True)
        try:
            assert live.wait("swarm/alive/stalls/main"), "the stalling service never became ready"
            proc.terminate()
            started = time.monotonic()
            _, stderr = proc.communicate(timeout=SHUTDOWN_LIMIT_S + 10)
            elapsed = time.monotonic() - started
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 1, stderr
    assert elapsed >= SHUTDOWN_LIMIT_S - 0.1, f"stopped after {elapsed:.2f} s, before the limit: nothing hung?"
    assert "Timeout (" in stderr and "in undeclare" in stderr, stderr


def _zenoh_threads(pid: int) -> set[str]:
    """Names of ``pid``'s Zenoh runtime threads (``app-0``, ``rx-1``, ...: Zenoh names them after its runtimes)."""
    from pathlib import Path

    names = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
        except OSError:
            continue
        if name.split("-")[0] in ("app", "rx", "tx", "net", "acc"):
            names.add(name)
    return names


def test_zenoh_works_on_one_thread_unless_the_environment_says_otherwise(router: str, gate_path) -> None:
    """By default a service's Zenoh runs its async work on one thread (shared/zenoh_config.py
    ZENOH_RUNTIME_DEFAULT: half the context switches); a ZENOH_RUNTIME of the user's own is kept."""
    import os
    import subprocess

    base = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    with open_session(router) as session:
        live = Liveliness(session)
        for instance, extra in (("one", {}), ("own", {"ZENOH_RUNTIME": "(rx: (worker_threads: 3))"})):
            proc = subprocess.Popen([sys.executable, "-m", "services.planner", "--connect", router, "--scenario",
                                     str(gate_path), "--instance", instance, "--log-level", "WARNING"],
                                    env={**base, **extra})
            try:
                assert live.wait(f"swarm/alive/planner/{instance}"), "the planner never became ready"
                threads = _zenoh_threads(proc.pid)
                if instance == "one":
                    # (and app-N blocking-pool threads)
                    assert "app-0" in threads and all(t.startswith("app-") for t in threads), threads
                else:
                    # rx threads of the user's runtime (which of rx-N are alive varies: CI once saw rx-1 and
                    # rx-2 without rx-0), none of which the default's one app runtime has
                    assert any(t.startswith("rx-") for t in threads) and "tx-0" in threads, threads
            finally:
                proc.terminate()
                assert proc.wait(timeout=10) == 0


SIGNAL_ON_ANOTHER_THREAD = """
import signal, sys, threading
from shared.runtime import stop_on_signals
stop = stop_on_signals("t")
other = threading.Thread(target=threading.Event().wait, args=(10,), daemon=True)  # a Zenoh thread, say
other.start()
threading.Timer(0.3, signal.pthread_kill, (other.ident, signal.SIGTERM)).start()
print("stopped" if stop.wait() else "not stopped", flush=True)  # a wait with no time-out
"""


def test_a_signal_that_lands_on_another_thread_still_stops_a_wait_with_no_time_out() -> None:
    """The handler runs only when the main thread wakes: the stop signal's wait wakes on its own (a plain
    Event.wait here hung: the shutdown test above timed out in CI when SIGTERM landed on a Zenoh thread)."""
    import subprocess

    result = subprocess.run([sys.executable, "-c", SIGNAL_ON_ANOTHER_THREAD], cwd=ROOT, capture_output=True,
                            text=True, timeout=30)
    assert result.returncode == 0 and result.stdout.strip() == "stopped", result.stdout + result.stderr


def test_a_child_that_exits_before_its_ready_line_is_reported_with_what_it_last_said() -> None:
    """CI once saw ``sitl exited with code 1 before it was ready`` and nothing more: the test had sent the
    child's lines to a list of its own. The failure now quotes them."""
    lines: list[str] = []
    procs = ProcessGroup(on_line=lambda _name, line: lines.append(line))
    child = procs.start("early", [sys.executable, "-c", "import sys; print('one', flush=True);"
                                                        " print('two: why', file=sys.stderr);"
                                                        " sys.exit(1)"], ready_prefix="never")
    try:
        with pytest.raises(RuntimeError) as caught:
            procs.wait_ready_line(child, 20)
    finally:
        procs.stop()
    assert str(caught.value) == "early exited with code 1 before it was ready; its last lines: one | two: why"
    assert lines == ["one\n", "two: why\n"]
