"""Real-time scheduling for the flight-critical services: the router, the radio and mocap bridges, the
followers and the planner. The dashboard and every tool stay at normal priority.

On a busy workstation (a browser, a build, the next sweep) the flight path must still run at 100 Hz: a
service in a real-time class (``SCHED_RR``) runs before every normal process the moment it wakes, and its
memory is locked so a page of it is never evicted and faulted back in from disk. Both need a privilege
(root, ``CAP_SYS_NICE`` / ``CAP_IPC_LOCK``, or ``RLIMIT_RTPRIO`` / ``RLIMIT_MEMLOCK``); without it a service
flies at normal priority as it always has, and says so in one line. docs/timing.md
says how a lab grants it (limits.d for ``swarmpath run``, systemd, docker-compose).

Must be called before the Zenoh session opens: threads inherit their creator's class, so Zenoh's own
threads (which run the subscriber callbacks) get it too.
"""

from __future__ import annotations

import ctypes
import os
import resource
import threading
from dataclasses import dataclass
from pathlib import Path

PRIORITY = {"radio": 30, "mocap": 29, "router": 28, "follower": 27, "planner": 26, "sitl": 30}
"""SCHED_RR priority per service: the radio bridge (the last line before the drones) above its inputs. The
firmware in simulation and its physics bridge (``swarmpath sitl``: the drones' own processors) level with the
radio: below the flight services (20, 27) the firmware ran late, its estimate went 15-45 cm off and drones left
the arena (docs/hardware.md, "Against the real firmware"). At most ``MAX_PRIORITY``, so a lab's ``rtprio``
limit of that suffices."""
MAX_PRIORITY = 30
POLICY = os.SCHED_RR
"""Round-robin rather than FIFO: the followers share one priority, and a runaway among them is sliced."""
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4
MODES = ("auto", "off")
"""``--realtime``: ``auto`` raises the priority when permitted (else says why once), ``off`` never does."""
REALTIME_ENV = "SWARMPATH_REALTIME"
"""The ``--realtime`` default of every service and of ``swarmpath run`` (the test suite sets ``off`` for the
tests that do not fly, so that their services never compete with a flight's)."""
SAID_ENV = "SWARMPATH_REALTIME_SAID"
"""Set by ``swarmpath run`` once it has said on the terminal that priorities cannot be raised: its services
then put that line in their logs only (as INFO), not on the terminal eight times over."""


@dataclass(frozen=True)
class Realtime:
    """What :func:`raise_priority` did: the priority (0: normal), memory locked, and why not (empty if it did)."""

    priority: int
    memory_locked: bool
    problem: str

    @property
    def by_choice(self) -> bool:
        """Normal priority because it was asked for or is meant (not for want of the privilege)."""
        return self.problem in (NOT_FLIGHT_CRITICAL, OFF)

    def describe(self, service: str) -> str:
        if self.priority:
            return (f"{service}: real-time priority {self.priority} (SCHED_RR)"
                    + (", memory locked" if self.memory_locked else f"; memory not locked: {self.problem}"))
        advice = "" if self.by_choice else "; see docs/timing.md"
        return f"{service}: normal priority ({self.problem}){advice}"


NOT_FLIGHT_CRITICAL, OFF = "not flight-critical", "--realtime off"


def _not_permitted(priority: int, why: str) -> str:
    if _has_capability(CAP_SYS_NICE) and (budget := _cgroup_rt_budget_us()) == 0:
        # permitted, but its control group may spend no time in the real-time class (a container's default
        # where the kernel groups real-time time, as on cgroup v1)
        return (f"SCHED_RR {priority} {why}: CAP_SYS_NICE is held, but this control group's real-time budget "
                f"(cpu.rt_runtime_us) is {budget}: give it one (dockerd --cpu-rt-runtime, the container's "
                "cpu_rt_runtime)")
    limit, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return f"SCHED_RR {priority} {why}: needs CAP_SYS_NICE or an rtprio limit of at least {priority}, which is {limit}"


CAP_SYS_NICE, CAP_IPC_LOCK = 23, 14
CPU_CGROUPS = Path("/sys/fs/cgroup/cpu")
"""cgroup v1's cpu hierarchy, where the kernel gives each control group a real-time budget."""


def _cgroup_rt_budget_us() -> int | None:
    """The real-time budget per period of this process's control group [us] (None where there is none to read).
    Its path in the hierarchy, or the hierarchy's root where a container sees only its own group there."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, controllers, path = line.split(":", 2)
        if "cpu" in controllers.split(","):
            for group in (CPU_CGROUPS / path.lstrip("/"), CPU_CGROUPS):
                try:
                    return int((group / "cpu.rt_runtime_us").read_text())
                except (OSError, ValueError):
                    continue
    return None


def _has_capability(bit: int) -> bool:
    """Whether this process's effective capabilities hold ``bit`` (root's, unless dropped, do)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return bool(int(line.split()[1], 16) >> bit & 1)
    except OSError:
        pass
    return False


def _lock_memory() -> str:
    """Lock every page once it is touched, now and later; the problem, or empty. On fault, not all at once:
    each thread's stack and each arena is reserved far beyond what it uses, and populating them whole would
    take several times the memory. Only when the limit cannot bite (root or an unlimited ``RLIMIT_MEMLOCK``):
    past a finite limit, later allocations would fail, not just go unlocked."""
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if not _has_capability(CAP_IPC_LOCK) and soft != resource.RLIM_INFINITY:
        return f"no CAP_IPC_LOCK and a memlock limit of {soft} bytes, not unlimited"
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:
        return "no libc"
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
        return f"mlockall: {os.strerror(ctypes.get_errno())}"
    return ""


def _set_every_thread(priority: int) -> None:
    """SCHED_RR at ``priority`` for each thread of this process (the call acts on one thread on Linux)."""
    for tid in (int(t) for t in os.listdir("/proc/self/task")):
        try:
            os.sched_setscheduler(tid, POLICY, os.sched_param(priority))
        except ProcessLookupError:  # a thread that has just ended
            pass


def raise_priority(service: str, mode: str = "auto") -> Realtime:
    """Put this process in the real-time class at ``service``'s priority and lock its memory, if permitted
    and ``mode`` is ``auto``; never raises. A service not in :data:`PRIORITY` is left alone."""
    priority = PRIORITY.get(service, 0)
    if mode == "off" or not priority:
        return Realtime(0, False, OFF if mode == "off" else NOT_FLIGHT_CRITICAL)
    try:
        _set_every_thread(priority)
    except PermissionError:
        return Realtime(0, False, _not_permitted(priority, "not permitted"))
    except OSError as exc:
        return Realtime(0, False, f"SCHED_RR {priority}: {exc.strerror}")
    return Realtime(priority, not (problem := _lock_memory()), problem)


def realtime_problem() -> str:
    """Why this user's processes could not raise their priority (empty if they can), tried on a thread of its
    own so that nothing here changes."""
    result: list[str] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, POLICY, os.sched_param(MAX_PRIORITY))
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            result.append("")
        except OSError as exc:
            result.append(_not_permitted(MAX_PRIORITY, f"({exc.strerror})"))

    probe = threading.Thread(target=attempt, name="realtime-probe")
    probe.start()
    probe.join()
    return result[0] if result else "the probe failed"
