"""A secured bus on loopback: ``swarmpath secure init`` writes the keys and configs; real routers, services and
sessions prove who may connect, publish and receive (mutual TLS, the routers' access rules)."""

from __future__ import annotations

import datetime
import importlib.util
import json
import os
import re
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from cryptography import x509

from shared import messages as m
from shared.zenoh_config import zenoh_config
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE
from swarmpath.secure.acl import ROLES, SERVICE_ROLES
from swarmpath.secure.certificates import check_certificates, init, lab_grants_ros2_commands
from tests.conftest import ROOT, SCENARIOS, run_cli
from tests.support.zenoh_helpers import Liveliness, query_status, wait_until

GATE = SCENARIOS / "gate.yaml"


@pytest.fixture(scope="module")
def keys_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("secure") / "lab"
    init(directory, {"mocap": "10.10.0.1", "radio": "10.10.0.2", "ws": "10.10.0.3"})
    return directory


def test_init_writes_owner_only_keys_a_certificate_per_role_and_a_config_per_host(keys_dir: Path) -> None:
    assert stat.S_IMODE(keys_dir.stat().st_mode) == 0o700
    for role in ROLES:
        assert stat.S_IMODE((keys_dir / f"{role}.key").stat().st_mode) == 0o600
        cert = x509.load_pem_x509_certificate((keys_dir / f"{role}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value == f"swarmpath-{role}"
    assert stat.S_IMODE((keys_dir / "ca.key").stat().st_mode) == 0o600
    router = x509.load_pem_x509_certificate((keys_dir / "router.pem").read_bytes())
    addresses = {str(a) for a in router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
                 .get_values_for_type(x509.IPAddress)}
    assert addresses == {"127.0.0.1", "10.10.0.1", "10.10.0.2", "10.10.0.3"}
    mocap = json.loads((keys_dir / "router-mocap.json5").read_text().split("\n", 1)[1])
    assert mocap["listen"]["endpoints"] == ["tls/10.10.0.1:7447", "tls/127.0.0.1:7447"]
    assert mocap["connect"]["endpoints"] == ["tls/10.10.0.2:7447", "tls/10.10.0.3:7447"]
    assert mocap["transport"]["link"]["protocols"] == ["tls"] and mocap["access_control"]["enabled"]
    for role in SERVICE_ROLES:
        service = json.loads((keys_dir / f"{role}.json5").read_text().split("\n", 1)[1])
        assert service["mode"] == "client" and service["listen"]["endpoints"] == []


def test_init_refuses_to_overwrite_and_bad_flags_are_one_line(keys_dir: Path, tmp_path: Path) -> None:
    again = run_cli("secure", "init", str(keys_dir))
    assert again.returncode == 2 and "not empty" in again.stderr and "Traceback" not in again.stderr
    bad = run_cli("secure", "init", str(tmp_path / "x"), "--hosts", "radio=not-an-address")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "not an IP address" in bad.stderr


def test_an_expired_or_missing_certificate_is_one_clear_line(keys_dir: Path, tmp_path: Path) -> None:
    later = datetime.datetime.now(datetime.UTC) + datetime.timedelta(days=400)
    assert "expired on" in check_certificates(keys_dir, "radio", now=later)
    assert check_certificates(keys_dir, "radio") is None
    missing = run_cli("run", str(GATE), "--secure", str(tmp_path / "nothing"))
    assert missing.returncode == 2 and "missing (run swarmpath secure init" in missing.stderr
    assert missing.stderr.count("\n") == 1


def test_only_a_lab_made_so_lets_the_ros2_bridge_command_and_run_says_so_in_one_line(keys_dir: Path,
                                                                                      tmp_path: Path) -> None:
    granting = tmp_path / "lab"
    made = run_cli("secure", "init", str(granting), "--ros2-commands")
    assert made.returncode == 0, made.stderr
    assert lab_grants_ros2_commands(granting) and not lab_grants_ros2_commands(keys_dir)
    rules = json.loads((granting / "router.json5").read_text().split("\n", 1)[1])["access_control"]
    ros2 = next(p for p in rules["policies"] if p["subjects"] == ["ros2"])
    granted = [r for r in rules["rules"] if r["id"] in ros2["rules"] and r["flows"] == ["ingress"]]
    assert any("swarm/cmd" in r["key_exprs"] for r in granted)
    refused = run_cli("run", str(GATE), "--secure", str(keys_dir), "--ros2", "--ros2-commands")
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
    assert "secure init --ros2-commands" in refused.stderr


class SecureBus:
    """A router with the generated router config on a free loopback port, and sessions by role."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        self.procs = ProcessGroup()
        router = self.procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--zenoh-config",
                                             str(directory / "router.json5"), "--listen", self.endpoint],
                                  ready_prefix=READY_LINE)
        self.procs.wait_ready_line(router, 20)

    def session(self, role: str) -> zenoh.Session:
        return zenoh.open(zenoh_config(connect=[self.endpoint], config_file=str(self.directory / f"{role}.json5")))

    def service(self, name: str, module: str, role: str, *extra: str) -> None:
        self.procs.start(name, [sys.executable, "-m", module, "--connect", self.endpoint, "--zenoh-config",
                                str(self.directory / f"{role}.json5"), "--scenario", str(GATE), *extra])

    def stop(self) -> dict[str, int | None]:
        return self.procs.stop()


@pytest.fixture
def bus(keys_dir: Path) -> Iterator[SecureBus]:
    secured = SecureBus(keys_dir)
    try:
        yield secured
    finally:
        secured.stop()


def counter(counts: dict[str, int], name: str):
    """A subscriber callback counting its samples in ``counts[name]``."""
    def count(_sample: zenoh.Sample) -> None:
        counts[name] += 1
    return count


def _setpoint(seq: int) -> bytes:
    return m.encode(m.Setpoint(stamp_ns=time.time_ns(), seq=seq, position=(-3.6, 1.5, 1.0), velocity=(0.0, 0.0, 0.0),
                               yaw=0.0))


def _pose(seq: int) -> bytes:
    return m.encode(m.Pose(stamp_ns=time.time_ns(), seq=seq, position=(0.0, 0.0, 0.0),
                           orientation=m.IDENTITY_QUATERNION))


def _batch(seq: int) -> bytes:
    return m.encode(m.SetpointBatch(stamp_ns=time.time_ns(), seq=seq, ids=("cf1",), positions=((-3.6, 1.5, 1.0),),
                                    velocities=((0.0, 0.0, 0.0),), yaws=(0.0,)))


def _frame(seq: int) -> bytes:
    return m.encode(m.MocapFrame(stamp_ns=time.time_ns(), seq=seq, ids=("cf1",), positions=((0.0, 0.0, 0.0),),
                                 orientations=(m.IDENTITY_QUATERNION,)))


def test_without_a_certificate_nothing_connects(bus: SecureBus, keys_dir: Path) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([bus.endpoint]))
    conf.insert_json5("connect/timeout_ms", "3000")
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(keys_dir / "ca.pem")))
    with pytest.raises(zenoh.ZError):  # the router demands a certificate our authority signed
        zenoh.open(conf)
    plain = run_cli("cmd", "takeoff", "--connect", bus.endpoint.replace("tls/", "tcp/"), timeout=30)
    assert plain.returncode != 0 and "Traceback" not in plain.stderr


def test_each_role_publishes_only_its_own_topics_and_the_radio_bridge_never_sees_a_forgery(bus: SecureBus) -> None:
    """The dashboard's certificate cannot publish a setpoint or a pose, nor declare another service's presence, nor
    the planner's or the ROS 2 bridge's a command; the radio bridge (a real one) counts none of them, while a
    follower's setpoints reach it."""
    bus.service("radio", "services.radio_bridge", "radio")
    received: dict[str, int] = {"setpoint": 0, "batch": 0, "pose": 0, "frame": 0, "cmd": 0}
    with bus.session("radio") as radio_eye, bus.session("dashboard") as dashboard, \
            bus.session("follower") as follower, bus.session("planner") as planner, bus.session("ros2") as ros2:
        subs = [radio_eye.declare_subscriber(key, counter(received, name)) for name, key in
                (("setpoint", "swarm/drone/*/setpoint"), ("batch", "swarm/follower/*/setpoints"),
                 ("pose", "swarm/drone/*/pose"),
                 ("frame", "swarm/mocap/*/frame"), ("cmd", "swarm/cmd"))]
        presence = Liveliness(radio_eye)  # another client: the dashboard's own session sees its own tokens
        assert presence.wait("swarm/alive/radio/main", timeout_s=20)
        for seq in range(50):
            dashboard.put("swarm/drone/cf1/setpoint", _setpoint(seq))
            dashboard.put("swarm/follower/cf1/setpoints", _batch(seq))
            dashboard.put("swarm/drone/cf1/pose", _pose(seq))
            follower.put("swarm/mocap/main/frame", _frame(seq))   # a follower reads frames, never writes them
            for commander in (planner, ros2):  # the ROS 2 bridge commands only in a lab made to let it
                commander.put("swarm/cmd", m.encode(m.Command(stamp_ns=time.time_ns(), seq=seq, command="estop",
                                                              drones=())))
        token = dashboard.liveliness().declare_token("swarm/alive/radio/forged")
        time.sleep(1.0)  # what was refused cannot be waited for: give it the time a delivery takes, many times over
        forged_seen = "swarm/alive/radio/forged" in presence.alive()
        status = query_status(dashboard, "swarm/svc/radio/main/status")
        assert received == {"setpoint": 0, "batch": 0, "pose": 0, "frame": 0, "cmd": 0}, received
        assert status.msgs_in == 0 and not forged_seen, (status, forged_seen)
        for seq in range(50):
            follower.put("swarm/drone/cf1/setpoint", _setpoint(seq))
            time.sleep(0.005)
        assert wait_until(lambda: received["setpoint"] == 50, 10), received
        assert wait_until(lambda: query_status(dashboard, "swarm/svc/radio/main/status").msgs_in >= 1, 10)
        token.undeclare()
        for sub in subs:
            sub.undeclare()
        presence.close()


def test_setpoints_reach_only_the_radio_bridge_the_recorder_and_the_ros2_bridge(bus: SecureBus) -> None:
    got: dict[str, int] = {"radio": 0, "dashboard": 0, "ros2": 0, "planner": 0, "mocap": 0}
    sessions = {role: bus.session(role) for role in got}
    try:
        subs = [s.declare_subscriber(key, counter(got, role)) for role, s in sessions.items()
                for key in ("swarm/drone/*/setpoint", "swarm/follower/*/setpoints")]
        with bus.session("follower") as follower:
            for key, payload in (("swarm/drone/cf2/setpoint", _setpoint), ("swarm/follower/cf2/setpoints", _batch)):
                publisher = follower.declare_publisher(key)
                assert wait_until(lambda: publisher.matching_status.matching, 10)  # noqa: B023
                for seq in range(20):
                    publisher.put(payload(seq))
            assert wait_until(lambda: got["radio"] == got["dashboard"] == got["ros2"] == 40, 10), got
            time.sleep(0.5)  # the refused deliveries, had they happened, would have arrived with the others
        assert got["planner"] == 0 and got["mocap"] == 0, got
        for sub in subs:
            sub.undeclare()
    finally:
        for s in sessions.values():
            s.close()


ROS2 = importlib.util.find_spec("rclpy") is not None
"""With ROS 2 installed (make test installs it), the secured flight runs the ROS 2 bridge too, under its role."""


def test_swarmpath_run_flies_the_gate_over_mutual_tls_with_access_control(keys_dir: Path, tmp_path: Path) -> None:
    record = tmp_path / "secure.mcap"
    ros2 = ["--ros2"] if ROS2 else []
    env = {**os.environ, "ROS_DOMAIN_ID": str(40 + os.getpid() % 50), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    result = subprocess.run([sys.executable, "-m", "swarmpath", "run", str(GATE), "--secure", str(keys_dir), "--json",
                             "--record", str(record), *ros2], cwd=ROOT, capture_output=True, text=True, timeout=120,
                            env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary["reached_goal"] and summary["collisions"] == 0
    log = Path(summary["log"]).read_text()
    assert "tls/127.0.0.1" in log  # the router's ready line: TLS only
    if ROS2:  # its role's certificate let it in and its frames reach it
        took = re.search(r"ros2\S* INFO (\d+) mocap frames in", log)
        assert took and int(took[1]) > 500, log[-3000:]


def _listening(pid: int) -> list[str]:
    """The local addresses process ``pid`` listens on (TCP and UDP), from ``ss``."""
    out = subprocess.run(["ss", "-H", "-l", "-n", "-p", "-t", "-u"], capture_output=True, text=True, check=True).stdout
    return [line.split()[4] for line in out.splitlines() if f"pid={pid}," in line]


def test_services_listen_nowhere_unless_told_and_the_router_keeps_its_config_s_endpoints(router: str,
                                                                                       tmp_path: Path) -> None:
    procs = ProcessGroup()
    try:
        planner = procs.start("planner", [sys.executable, "-m", "services.planner", "--connect", router,
                                          "--scenario", str(GATE)])
        with zenoh.open(zenoh_config(connect=[router], mode="client")) as session:
            presence = Liveliness(session)
            assert presence.wait("swarm/alive/planner/main", timeout_s=20)
            presence.close()
        assert _listening(planner.proc.pid) == [], "a peer connected to its router listens on nothing"
        port = free_port()
        config = tmp_path / "router.json5"
        config.write_text(json.dumps({"mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]}}))
        lab = procs.start("lab-router", [sys.executable, "-m", "swarmpath", "router", "--zenoh-config", str(config)],
                          ready_prefix=READY_LINE)
        procs.wait_ready_line(lab, 20)
        assert _listening(lab.proc.pid) == [f"127.0.0.1:{port}"], "the file's endpoint, not tcp/[::]:7447"
    finally:
        procs.stop()
