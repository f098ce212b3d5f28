"""Three lab machines in Linux network namespaces, one bridge between them: a mocap host, a radio host and a
workstation, each with its own router (the routers linked to each other), the services split across them as
a lab would run them, every link mutual TLS with the routers' access rules (``swarmpath secure init``).

Needs root (``ip netns``); addresses exist only inside the namespaces this module creates, which it removes.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarmpath.live.processes import ProcessGroup
from swarmpath.live.router import READY_LINE
from swarmpath.secure.certificates import init
from tests.conftest import ROOT, SCENARIOS

GATE = SCENARIOS / "gate.yaml"
HOSTS = ("mocap", "radio", "ws")


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


def _netns_usable() -> str | None:
    """Why network namespaces cannot be used here, or None."""
    if os.geteuid() != 0:
        return "needs root for ip netns"
    if shutil.which("ip") is None:
        return "needs iproute2 (ip)"
    probe = f"spprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
        _ip("netns", "del", probe)
    except (subprocess.CalledProcessError, OSError) as exc:
        return f"ip netns does not work here: {exc}"
    return None


SKIP = _netns_usable()
pytestmark = pytest.mark.skipif(SKIP is not None, reason=SKIP or "")


class Lab:
    """The namespaces ``{tag}-lan`` (a bridge) and one per host, each host at ``10.{subnet}.{k}/24``."""

    def __init__(self, tmp: Path) -> None:
        self.tag = f"sp{os.getpid() % 100000}"
        octet = 100 + os.getpid() % 100
        self.addr = {h: f"10.{octet}.0.{k + 1}" for k, h in enumerate(HOSTS)}
        self.ns = {h: f"{self.tag}-{h}" for h in HOSTS}
        self.lan = f"{self.tag}-lan"
        self.created: list[str] = []
        self.keys = tmp / "lab-keys"
        init(self.keys, self.addr)
        self.procs = ProcessGroup()
        try:
            self._network()
        except BaseException:
            self.close()
            raise

    def _add(self, ns: str) -> None:
        _ip("netns", "add", ns)
        self.created.append(ns)
        _ip("-n", ns, "link", "set", "lo", "up")

    def _network(self) -> None:
        self._add(self.lan)
        _ip("-n", self.lan, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.lan, "link", "set", "br0", "up")
        for k, host in enumerate(HOSTS):
            self._add(self.ns[host])
            port = f"p{k}"
            _ip("link", "add", "eth0", "netns", self.ns[host], "type", "veth", "peer", "name", port, "netns", self.lan)
            _ip("-n", self.ns[host], "addr", "add", f"{self.addr[host]}/24", "dev", "eth0")
            _ip("-n", self.ns[host], "link", "set", "eth0", "up")
            _ip("-n", self.lan, "link", "set", port, "master", "br0")
            _ip("-n", self.lan, "link", "set", port, "up")

    def argv(self, host: str, *argv: str) -> list[str]:
        return ["ip", "netns", "exec", self.ns[host], *argv]

    def router(self, host: str) -> None:
        child = self.procs.start(f"router-{host}", self.argv(host, sys.executable, "-m", "swarmpath", "router",
                                                             "--zenoh-config", str(self.keys / f"router-{host}.json5")),
                                 ready_prefix=READY_LINE)
        self.procs.wait_ready_line(child, 20)

    def service(self, host: str, name: str, module: str, role: str, *extra: str) -> None:
        self.procs.start(name, self.argv(host, sys.executable, "-m", module, "--zenoh-config",
                                         str(self.keys / f"{role}.json5"), "--scenario", str(GATE), *extra))

    def probe(self, host: str, role: str, *args: str) -> subprocess.Popen[str]:
        return subprocess.Popen(self.argv(host, sys.executable, "-m", "tests.support.netns_probe", args[0],
                                          str(self.keys / f"{role}.json5"), *args[1:]),
                                cwd=ROOT, stdout=subprocess.PIPE, text=True)

    def probe_result(self, host: str, role: str, *args: str, timeout: float = 30) -> dict:
        out, _ = self.probe(host, role, *args).communicate(timeout=timeout)
        return json.loads(out.strip().splitlines()[-1])

    def fly(self, *extra: str, record: Path) -> subprocess.Popen[str]:
        """``swarmpath run`` on the workstation, the mocap and radio bridges left to their own hosts."""
        return subprocess.Popen(self.argv("ws", sys.executable, "-m", "swarmpath", "run", str(GATE), "--secure",
                                          str(self.keys), "--connect", "tls/localhost:7447", "--external",
                                          "radio,mocap", "--json", "--verbose", "--record", str(record), *extra),
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def close(self) -> None:
        self.procs.stop(timeout_s=25.0)
        for ns in reversed(self.created):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        self.created.clear()


@pytest.fixture
def lab(tmp_path: Path) -> Iterator[Lab]:
    built = Lab(tmp_path)
    try:
        for host in HOSTS:
            built.router(host)
        built.service("radio", "radio", "services.radio_bridge", "radio", "--backend", "sim")
        built.service("mocap", "mocap", "services.mocap_bridge", "mocap", "--source", "sim")
        yield built
    finally:
        built.close()
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert built.tag not in left, f"namespaces left behind: {left}"


def test_the_mission_flies_across_three_hosts_and_strangers_and_wrong_roles_are_kept_out(lab: Lab,
                                                                                       tmp_path: Path) -> None:
    # a session without a certificate, from the workstation, to the radio host's router: no connection
    stranger = subprocess.run(lab.argv("ws", sys.executable, "-m", "swarmpath", "cmd", "takeoff", "--connect",
                                       f"tls/{lab.addr['radio']}:7447"), cwd=ROOT, capture_output=True, text=True,
                              timeout=60)
    assert stranger.returncode != 0 and "cannot open Zenoh session" in stranger.stderr, stranger.stderr[-500:]
    # the dashboard's certificate on the workstation cannot get a setpoint or a pose to the radio host
    watcher = lab.probe("radio", "radio", "count", "swarm/drone/cf1/setpoint", "4")
    assert watcher.stdout is not None and watcher.stdout.readline().strip() == "listening"
    lab.probe("ws", "dashboard", "put", "swarm/drone/cf1/setpoint", "50").wait(30)
    lab.probe("ws", "dashboard", "put", "swarm/drone/cf1/pose", "50").wait(30)
    lab.probe("ws", "follower", "put", "swarm/drone/cf1/setpoint", "20").wait(30)  # the one role allowed
    out, _ = watcher.communicate(timeout=30)
    assert json.loads(out.strip().splitlines()[-1]) == {"count": 20}, "only the follower's 20 setpoints crossed"

    flight = lab.fly(record=tmp_path / "lab.mcap")
    out, err = flight.communicate(timeout=150)
    assert flight.returncode == 0, err[-3000:]
    summary = json.loads(out)
    assert summary["reached_goal"] and summary["collisions"] == 0


def test_the_radio_host_s_router_dies_mid_flight_drones_land_and_everything_reconnects(lab: Lab,
                                                                                   tmp_path: Path) -> None:
    flight = lab.fly(record=tmp_path / "cut.mcap")
    router = next(c for c in lab.procs.children if c.name == "router-radio")
    lines: list[str] = []
    started = threading.Event()

    def read_log() -> None:
        assert flight.stderr is not None
        for line in flight.stderr:
            lines.append(line)
            if "sent start" in line:
                started.set()

    reader = threading.Thread(target=read_log, daemon=True)
    reader.start()
    assert started.wait(60), "".join(lines)[-3000:]
    time.sleep(3.0)  # mid-flight: three seconds into the mission (the moment is chosen, not a readiness wait)
    router.proc.send_signal(signal.SIGKILL)
    router.proc.wait(5)
    flight.wait(120)
    reader.join(10)
    err = "".join(lines)
    assert flight.returncode == 3 and "lost sight of radio" in err, err[-3000:]  # run says where it broke
    lab.procs.children.remove(router)
    lab.router("radio")  # the radio host's router is back: the bridges reconnect by themselves
    states = lab.probe_result("ws", "operator", "states", "25", "4", "landed")
    assert set(states) == {"cf1", "cf2", "cf3", "cf4"}, states
    assert all(s.startswith("landed") for s in states.values()), states  # cut off, the bridge landed them
    assert all("landing" in s for s in states.values()), states  # ... by its own safety rules
