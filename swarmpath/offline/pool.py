"""Many offline runs over every core: the runs split into one batch per worker process, stepped in parallel.

A run's result does not depend on the batch it is stepped in (each run's arithmetic is its own, row by
row), so the split changes nothing but the wall time: same trajectories and summaries to the bit as one
:class:`~swarmpath.offline.runner.OfflineBatch` of every run (tests/test_offline_pool.py). Small batches stay in
this process: below ``MIN_RUNS_PER_WORKER`` runs a worker, a smaller batch saves less than it costs.

Workers are forked from this process when it has no thread of its own (``swarmpath sweep``), else from a fork
server that has imported the offline runner once (a library caller with threads, such as Zenoh's); they are
stopped when the runs are done, when one fails, or when the caller is interrupted. Like any user of the fork
server, a script calling :func:`run_runs` from a process with threads needs the ``if __name__ == "__main__":``
guard.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, MutableSequence
from multiprocessing.connection import Connection, wait

from shared.scenario import Scenario
from swarmpath.offline.runner import DEFAULT_TIME_LIMIT_S, OfflineBatch, RunResult

MIN_RUNS_PER_WORKER = 24
"""Fewer runs than this a worker and splitting does not pay: a tick's cost is mostly fixed, whatever the
batch's size (docs/speed.md, "Choices in the code")."""
PROGRESS_POLL_S = 0.5
"""How often the progress callback is told how far the workers are [s, wall clock]."""


class WorkerFailed(RuntimeError):
    """A worker process raised, or died before sending its results."""


def available_cores() -> int:
    """Cores this process may run on (its affinity, not the machine's count)."""
    return max(1, len(os.sched_getaffinity(0)))


def worker_count(runs: int, jobs: int | None = None) -> int:
    """How many workers ``runs`` runs get: ``jobs`` if given (at most one per run), else one per available core
    with at least ``MIN_RUNS_PER_WORKER`` runs each; 1 means this process."""
    if jobs is not None:
        return max(1, min(jobs, runs))
    return max(1, min(available_cores(), runs // MIN_RUNS_PER_WORKER))


def _context() -> multiprocessing.context.BaseContext:
    """Fork when this process runs no thread of Python's and no Zenoh (a forked child then starts at once and
    inherits nothing half-done; NumPy's own BLAS threads are fork-safe); else a fork server that has imported
    the offline runner (forking other threads is unsafe)."""
    if threading.active_count() == 1 and "zenoh" not in sys.modules:
        return multiprocessing.get_context("fork")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["swarmpath.offline.runner"])
    atexit.register(_reap_helpers)
    return context


def _reap_helpers() -> None:
    """At exit, stop and wait for the fork server and its resource tracker: left to outlive this process,
    they become orphans that a container's init may never reap (zombies)."""
    from multiprocessing import forkserver, resource_tracker

    for helper in (forkserver._forkserver, resource_tracker._resource_tracker):
        stop = getattr(helper, "_stop", None)  # CPython's own way to stop them (private, present since 3.8)
        if stop is not None:
            try:
                stop()
            except Exception:  # not running, or already gone
                pass


def _work(sender: Connection, progress: MutableSequence[float], part: int, scenarios: list[Scenario], method: str,
          time_limit_s: float, model: str) -> None:
    """In a worker: one batch; its results (or its error, as text) through ``sender``, its fraction done in
    ``progress[part]`` (an array shared with the parent). A Ctrl-C reaches the
    whole process group: the parent stops the workers, they do not each print a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def report(fraction: float) -> None:
        progress[part] = fraction

    try:
        sender.send(("ok", OfflineBatch(scenarios, method, time_limit_s, model).run(on_progress=report)))
    except Exception as exc:
        sender.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        sender.close()


def run_runs(scenarios: list[Scenario], method: str = "swarmpath", time_limit_s: float = DEFAULT_TIME_LIMIT_S,
             model: str = "point", jobs: int | None = None,
             on_progress: Callable[[float], None] | None = None) -> list[RunResult]:
    """Every scenario's run (same drone count each), in the order given; over ``jobs`` worker processes
    (default: one per available core, see :func:`worker_count`). ``on_progress`` gets the fraction done.
    Raises :class:`WorkerFailed` if a worker does."""
    workers = worker_count(len(scenarios), jobs)
    if workers == 1:
        return OfflineBatch(scenarios, method, time_limit_s, model).run(on_progress=on_progress)
    OfflineBatch(scenarios[:1], method, time_limit_s, model)  # a bad argument fails here, not in a worker
    parts = [list(range(w, len(scenarios), workers)) for w in range(workers)]  # interleaved: similar lengths
    context = _context()
    progress = context.Array("d", workers, lock=False)
    receivers, processes = [], []
    results: list[RunResult | None] = [None] * len(scenarios)
    try:
        for w, part in enumerate(parts):
            receiver, sender = context.Pipe(duplex=False)
            process = context.Process(target=_work, name=f"swarmpath-offline-{w}", daemon=True,
                                      args=(sender, progress, w, [scenarios[i] for i in part], method,
                                            time_limit_s, model))
            process.start()
            sender.close()
            receivers.append(receiver)
            processes.append(process)
        waiting = dict(enumerate(receivers))
        while waiting:
            for receiver in wait(list(waiting.values()), PROGRESS_POLL_S):
                w = receivers.index(receiver)
                try:
                    status, payload = receiver.recv()
                except EOFError:
                    processes[w].join()
                    raise WorkerFailed(f"offline worker {w} died (exit code {processes[w].exitcode})") from None
                if status != "ok":
                    raise WorkerFailed(f"offline worker {w}: {payload}")
                for i, result in zip(parts[w], payload, strict=True):
                    results[i] = result
                del waiting[w]
            if on_progress:
                on_progress(sum(progress) / workers)
    finally:
        for process in processes:  # an error or an interrupt stops the others now
            if process.is_alive():
                process.terminate()
            process.join()
        for receiver in receivers:
            receiver.close()
    return results  # type: ignore[return-value]
