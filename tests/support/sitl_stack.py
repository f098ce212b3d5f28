"""The real firmware behind ``swarmpath sitl`` with only the radio bridge (``--backend cflib``) and the mocap
bridge (``--source sim``) on a router of its own, and a bus session of the test's: it commands a take-off and
watches the truth and the statuses, so a failure can be injected into one process mid-hover."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from shared import messages as m
from swarmpath.live.processes import Child, ProcessGroup, free_port
from swarmpath.live.router import READY_LINE as ROUTER_READY
from swarmpath.sitl.build import SOURCE_ENV, FirmwareBuildError, build
from swarmpath.sitl.cli import READY_LINE as SITL_READY
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until

SITL_READY_S = 90.0
"""Building cf2 on a first run (about 10 s alone, 30 s beside the suite's other worker), then each firmware's
hello and gyro calibration (about 2 s)."""


def built_firmware() -> Path:
    """``cf2`` for a firmware test: built from ``$SWARMPATH_FIRMWARE_SRC``; a one-line skip without it, a failure
    if it is set and the build fails."""
    if not os.environ.get(SOURCE_ENV):
        pytest.skip(f"{SOURCE_ENV} is not set (the firmware's source: swarmpath/sitl/build.py says where to get it)")
    try:
        return build()
    except FirmwareBuildError as exc:
        pytest.fail(str(exc))


class SitlStack:
    """Started on entering, everything stopped on leaving (the firmware too: a failure may have locked it)."""

    def __init__(self, scenario: Path, tmp: Path) -> None:
        self.scenario, self.tmp = scenario, tmp
        self.lines: list[str] = []
        self.procs = ProcessGroup(on_line=lambda name, line: self.lines.append(f"{name}: {line}"))
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.fleet = tmp / "crazyflies.yaml"
        self.truth: list[tuple[float, m.SimTruth]] = []
        self.status: list[tuple[float, m.DroneStatus]] = []
        self.changed = threading.Event()
        self.services: dict[str, Child] = {}

    def __enter__(self) -> SitlStack:
        try:
            self._start()
        except BaseException:
            self.__exit__()
            raise
        return self

    def _start(self) -> None:
        router = self.procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", self.endpoint],
                                  ready_prefix=ROUTER_READY)
        self.procs.wait_ready_line(router, 20)
        sitl = self.procs.start("sitl", [sys.executable, "-m", "swarmpath", "sitl", str(self.scenario),
                                         "--crazyflies-out", str(self.fleet), "--connect", self.endpoint],
                                ready_prefix=SITL_READY)
        self.procs.wait_ready_line(sitl, SITL_READY_S)
        self.session: zenoh.Session = open_session(self.endpoint)
        self.subs = [self.session.declare_subscriber("swarm/sim/truth", self._on_truth),
                     self.session.declare_subscriber("swarm/drone/*/status", self._on_status)]
        common = ["--connect", self.endpoint, "--scenario", str(self.scenario)]
        self.services["radio"] = self.procs.start("radio", [sys.executable, "-m", "services.radio_bridge", *common,
                                                            "--backend", "cflib", "--crazyflies", str(self.fleet)])
        self.services["mocap"] = self.procs.start("mocap", [sys.executable, "-m", "services.mocap_bridge", *common,
                                                            "--source", "sim"])
        live = Liveliness(self.session)
        assert live.wait("swarm/alive/mocap/main", timeout_s=20), self.lines[-10:]
        # ready: connected, its parameters written, mocap live
        assert live.wait("swarm/alive/radio/main", timeout_s=60), self.lines[-10:]

    def _on_truth(self, sample: zenoh.Sample) -> None:
        self.truth.append((time.monotonic(), m.decode(m.SimTruth, sample.payload.to_bytes())))

    def _on_status(self, sample: zenoh.Sample) -> None:
        self.status.append((time.monotonic(), m.decode(m.DroneStatus, sample.payload.to_bytes())))
        self.changed.set()

    def command(self, name: str) -> None:
        self.session.put("swarm/cmd", m.encode(m.Command(stamp_ns=time.time_ns(), seq=time.monotonic_ns(),
                                                         command=name, drones=())))

    def stream_setpoints(self, position: tuple[float, float, float]) -> threading.Event:
        """Publish a setpoint at ``position`` [m, world] at 50 Hz, as a follower would, until the returned event
        is set: the radio bridge then streams them to the drone (without, the high-level commander holds it)."""
        stop = threading.Event()
        publisher = self.session.declare_publisher("swarm/drone/cf1/setpoint")

        def run() -> None:
            seq = 0
            while not stop.wait(0.02):
                publisher.put(m.encode(m.Setpoint(stamp_ns=time.time_ns(), seq=seq, position=position,
                                                  velocity=(0.0, 0.0, 0.0), yaw=0.0)))
                seq += 1
            publisher.undeclare()

        threading.Thread(target=run, name="setpoints", daemon=True).start()
        return stop

    def position(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.truth[-1][1].positions[0])  # type: ignore[return-value]

    def state(self) -> str:
        return self.status[-1][1].state if self.status else ""

    def wait_state(self, state: str, timeout_s: float) -> bool:
        return wait_until(lambda: self.state() == state, timeout_s, self.changed)

    def height(self) -> float:
        return float(self.truth[-1][1].positions[0][2])

    def heights_since(self, t0: float) -> list[tuple[float, float]]:
        """(seconds since ``t0`` [monotonic], true height [m]) of every truth sample since then."""
        return [(t - t0, float(msg.positions[0][2])) for t, msg in self.truth if t >= t0]

    def reasons(self) -> list[str]:
        return [s.reason for _, s in self.status if s.reason]

    def stop_services(self) -> None:
        self.procs.stop({"radio", "mocap"}, timeout_s=10.0)

    def check(self) -> subprocess.CompletedProcess[str]:
        """``swarmpath check`` of the fleet (the radio bridge stopped first: one cflib per link)."""
        return subprocess.run([sys.executable, "-m", "swarmpath", "check", str(self.scenario), "--crazyflies",
                               str(self.fleet), "--json"], capture_output=True, text=True, timeout=60)

    def __exit__(self, *exc: object) -> None:
        for sub in getattr(self, "subs", []):
            sub.undeclare()
        if hasattr(self, "session"):
            self.session.close()
        self.procs.stop(timeout_s=10.0)
