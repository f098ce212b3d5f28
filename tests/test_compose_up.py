"""docker-compose.yml brought up for real: a Docker engine (started here if none runs), SwarmPath's images built
without a registry (``make image``'s and ``make image-ros2``'s script), and the three machines' profiles with the
workstation's ROS 2 bridge on one host through docker-compose.sim.yml (simulated drones and poses, everything
else the real file's: secure configs, mutual TLS, access rules, healthchecks, capabilities, volumes). From the
host, as the operator: the gate flown to its goal while a ROS 2 node of the host's watches it, the radio
machine's router restarted under a hovering swarm, and ``docker-compose down`` with the swarm in the air. One
deployment shares every check; nothing is left behind."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import read_records
from shared.scenario import load_scenario
from shared.zenoh_config import zenoh_config
from swarmpath.analysis.summary import GOAL_TOLERANCE_M
from swarmpath.live.processes import free_port
from swarmpath.live.run import MissionWatch
from swarmpath.secure.certificates import init
from tests.conftest import ROOT, SCENARIOS
from tests.support.docker_engine import Engine, EngineUnavailable, mounts_under

GATE = SCENARIOS / "gate.yaml"
HOSTS = {"mocap": "127.0.0.2", "radio": "127.0.0.3", "ws": "127.0.0.4"}
"""The three machines, as docker-compose.sim.yml places their routers."""
WORKSTATION = f"tls/{HOSTS['ws']}:7447"
SERVICES = ("mocap", "radio", "planner", "follower", "dashboard", "ros2")
ROS_ENV = {"ROS_DOMAIN_ID": str(91 + os.getpid() % 10), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
"""The bridge's domain and the host's node's: this run's own, discovery on this machine only."""
LISTENER = ROOT / "tests" / "support" / "ros2_listener.py"
HEALTHY_TIMEOUT_S = 120.0
"""Every healthcheck's first run comes an interval (10 s) after its container starts; a failing one is retried."""
STATE_TIMEOUT_S = 60.0
GOAL_TIMEOUT_S = 90.0


class Deployment:
    """The compose project on one engine, and what the test saw of it."""

    def __init__(self, engine: Engine, tmp: Path) -> None:
        self.engine = engine
        self.etc, self.runs = tmp / "etc", tmp / "runs"
        self.runs.mkdir()
        init(self.etc / "lab", HOSTS)
        shutil.copy(GATE, self.etc / "scenario.yaml")
        self.port = free_port()
        self.project = f"swarmpath{os.getpid()}"
        self.env = {**engine.env, "SWARMPATH_ETC": str(self.etc), "SWARMPATH_RUNS": str(self.runs),
                    "SWARMPATH_DASHBOARD_PORT": str(self.port), "ROS_DOMAIN_ID": ROS_ENV["ROS_DOMAIN_ID"]}
        self.operator = self.etc / "lab" / "operator.json5"
        self.seen: dict[str, object] = {}

    def compose_argv(self, *args: str) -> list[str]:
        """``docker-compose`` on the project with the three machines' profiles, then ``args``."""
        return ["docker-compose", "-p", self.project, "-f", "docker-compose.yml", "-f", "docker-compose.sim.yml",
                "--profile", "mocap", "--profile", "radio", "--profile", "workstation", "--profile", "ros2", *args]

    def compose(self, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run(self.compose_argv(*args), cwd=ROOT, env=self.env, capture_output=True, text=True,
                              timeout=timeout)

    def container(self, service: str) -> str:
        return f"{self.project}_{service}_1"

    def health(self) -> dict[str, str]:
        out = {}
        for service in SERVICES:
            got = self.engine.docker("inspect", "--format", "{{.State.Health.Status}}", self.container(service))
            out[service] = got.stdout.strip() or got.stderr.strip()
        return out

    def wait_healthy(self, services: tuple[str, ...] = SERVICES) -> dict[str, str]:
        deadline = time.monotonic() + HEALTHY_TIMEOUT_S
        while (health := self.health()) and any(health[s] != "healthy" for s in services):
            if time.monotonic() > deadline:
                break
            time.sleep(1.0)  # docker's health status has no event to wait on here: read once a second
        return health

    def cmd(self, command: str) -> None:
        done = subprocess.run([sys.executable, "-m", "swarmpath", "cmd", command, "--zenoh-config", str(self.operator),
                               "--connect", WORKSTATION], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr


def _wait_states(watch: MissionWatch, state: str, timeout_s: float = STATE_TIMEOUT_S) -> dict[str, str]:
    """Each drone's state once every one is in ``state`` (or the time is up)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        watch.refresh(0.1)
        states = {d: watch.status[d].state if d in watch.status else "?" for d in watch.scenario.drone_ids}
        if all(s == state for s in states.values()):
            return states
    return states


def _fly(deployment: Deployment, watch: MissionWatch) -> None:
    """The gate from the host: take off, start, reach the goal, land; what was seen along the way, and what a
    ROS 2 node on the host (tests/support/ros2_listener.py) received from the bridge's container meanwhile."""
    scenario, seen = watch.scenario, deployment.seen
    report = deployment.etc.parent / "ros2.json"
    listener = subprocess.Popen([sys.executable, str(LISTENER), "--report", str(report), "--drones",
                                 ",".join(scenario.drone_ids)], env={**os.environ, **ROS_ENV}, stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert listener.stdout is not None and listener.stdout.readline().strip() == "listener ready"
        _fly_watched(deployment, watch, listener)
        listener.communicate("report\n", timeout=30)
        seen["ros2"] = json.loads(report.read_text())
    finally:
        if listener.poll() is None:
            listener.kill()
            listener.wait(timeout=10)


def _fly_watched(deployment: Deployment, watch: MissionWatch, listener: subprocess.Popen[str]) -> None:
    scenario, seen = watch.scenario, deployment.seen
    deployment.cmd("takeoff")
    seen["took_off"] = _wait_states(watch, m.DroneState.FLYING)
    deployment.cmd("start")
    reasons: set[str] = set()
    goal, started, error = scenario.goal_slots(), time.monotonic(), np.inf
    while time.monotonic() - started < GOAL_TIMEOUT_S:
        watch.refresh(0.1)
        reasons |= {s.reason for s in watch.status.values() if s.reason.startswith(m.SAFETY_REASON_PREFIX)}
        if all(d in watch.position for d in scenario.drone_ids):
            here = np.array([watch.position[d] for d in scenario.drone_ids])
            error = float(np.linalg.norm(here - goal, axis=1).max())
            if error <= GOAL_TOLERANCE_M:
                break
    seen["goal_error_m"], seen["goal_after_s"] = error, time.monotonic() - started
    seen["safety_reasons"] = reasons
    assert listener.stdin is not None and listener.stdout is not None
    listener.stdin.write("land\n")  # the graph as the host's node sees it, mid-flight; compose offers no commands
    listener.stdin.flush()
    seen["ros2_land"] = listener.stdout.readline().strip()
    deployment.cmd("land")
    seen["landed"] = _wait_states(watch, m.DroneState.LANDED)


def _router_restart(deployment: Deployment, watch: MissionWatch) -> None:
    """The radio machine's router restarted under a hovering swarm: the bridge, cut off, lands it by its own
    rules, and once the router is back every bridge is on the bus again."""
    seen = deployment.seen
    deployment.cmd("takeoff")
    seen["hover"] = _wait_states(watch, m.DroneState.FLYING)
    restarted = deployment.engine.docker("restart", "--time", "5", deployment.container("router-radio"))
    seen["restarted"] = restarted.returncode
    seen["after_restart"] = _wait_states(watch, m.DroneState.LANDED)
    seen["reasons_after_restart"] = {d: s.reason for d, s in watch.status.items()}
    seen["healthy_again"] = deployment.wait_healthy()


def _down_in_the_air(deployment: Deployment, watch: MissionWatch) -> None:
    """``docker-compose down`` with the swarm hovering: the radio bridge lands it within its grace period."""
    seen = deployment.seen
    deployment.cmd("takeoff")
    seen["hover_before_down"] = _wait_states(watch, m.DroneState.FLYING)
    logs = subprocess.Popen(deployment.compose_argv("logs", "--no-color", "-f", "radio"), cwd=ROOT,
                            env=deployment.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    started = time.monotonic()
    down = deployment.compose("down", "--timeout", "25")
    seen["down"], seen["down_s"] = down.returncode, time.monotonic() - started
    try:
        seen["radio_log"], _ = logs.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        logs.kill()
        seen["radio_log"], _ = logs.communicate()


@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Deployment]:
    if shutil.which("docker-compose") is None:
        pytest.skip("no docker-compose (apt-get install docker-compose; make test installs it as root)")
    try:
        engine = Engine()
    except EngineUnavailable as exc:
        pytest.skip(f"no Docker engine: {exc}")
    deployment = Deployment(engine, tmp_path_factory.mktemp("compose"))
    try:
        for tag, extras in (("swarmpath:latest", ()), ("swarmpath-ros2:latest", ("ros2",))):
            built = subprocess.run([str(ROOT / "docker" / "build-image.sh"), tag, *extras], cwd=ROOT,
                                   env={**engine.env, "PIP": str(Path(sys.executable).with_name("pip"))},
                                   capture_output=True, text=True, timeout=600)
            assert built.returncode == 0, built.stdout + built.stderr
            deployment.seen[f"image {tag}"] = built.stdout.strip()
            print(built.stdout.strip())
        up = deployment.compose("up", "-d")
        assert up.returncode == 0, up.stderr
        deployment.seen["healthy"] = deployment.wait_healthy()
        with urllib.request.urlopen(f"http://127.0.0.1:{deployment.port}/api/health", timeout=10) as answer:
            deployment.seen["api_health"] = answer.status, json.loads(answer.read())
        scenario = load_scenario(GATE)
        config = zenoh_config(connect=[WORKSTATION], config_file=str(deployment.operator))
        with zenoh.open(config) as session:
            watch = MissionWatch(session, Keys("swarm"), scenario)
            try:
                _fly(deployment, watch)
                _router_restart(deployment, watch)
                _down_in_the_air(deployment, watch)
            finally:
                watch.close()
    finally:  # all is seen: the project down (a second time is a no-op), the engine stopped if started here
        deployment.compose("down", "--timeout", "25")
        deployment.seen["left"] = engine.docker("ps", "-a", "--filter",
                                                f"label=com.docker.compose.project={deployment.project}", "-q"
                                                ).stdout.split()
        started_here = engine.folder
        engine.close()
        deployment.seen["engine_left"] = ([*_processes_naming(str(started_here)), *mounts_under(started_here)]
                                          if started_here else [])
    yield deployment


def _processes_naming(text: str) -> list[str]:
    """The command lines that mention ``text`` (the engine's folder: dockerd, containerd, their shims)."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            line = cmdline.read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in line:
            found.append(line)
    return found


def test_every_service_is_healthy_and_the_dashboard_answers_on_loopback(deployment: Deployment) -> None:
    seen = deployment.seen
    for image in ("swarmpath:latest", "swarmpath-ros2:latest"):
        said = seen[f"image {image}"]
        assert "made from Debian's packages" in said or "base python" in said, said
    assert set(seen["healthy"].values()) == {"healthy"}, seen["healthy"]
    status, body = seen["api_health"]
    assert status == 200 and body, body


def test_the_gate_is_flown_through_the_containers_to_its_goal_with_no_safety_event(deployment: Deployment) -> None:
    seen = deployment.seen
    assert set(seen["took_off"].values()) == {m.DroneState.FLYING}, seen["took_off"]
    assert seen["goal_error_m"] <= GOAL_TOLERANCE_M, (seen["goal_error_m"], seen["goal_after_s"])
    print(f"goal reached {seen['goal_after_s']:.1f} s after start")
    assert not seen["safety_reasons"], seen["safety_reasons"]
    assert set(seen["landed"].values()) == {m.DroneState.LANDED}, seen["landed"]


def test_a_ros2_node_on_the_host_sees_the_swarm_from_the_bridge_s_container(deployment: Deployment) -> None:
    """The workstation's ``ros2`` profile (``ipc: host``: Fast DDS's shared memory) heard from the host, on the
    test's own domain: the topics, a PoseArray a mocap frame of the four drones, no command service (compose
    starts the bridge without ``--ros2-commands``)."""
    seen = deployment.seen
    ros2, flown_s = seen["ros2"], seen["goal_after_s"]
    assert ros2["topics"].get("/swarmpath/poses") == ["geometry_msgs/msg/PoseArray"], ros2["topics"]
    # the node's own client makes /swarmpath/land a name in the graph; no server answers it, nor is any other
    offered = [name for name in ("takeoff", "start", "estop") if f"/swarmpath/{name}" in ros2["services"]]
    assert offered == [] and "no /swarmpath/land service" in seen["ros2_land"], (ros2["services"], seen["ros2_land"])
    frames = ros2["frames"]
    assert len(frames) > 0.5 * 100 * flown_s, (len(frames), flown_s)  # the sim's mocap: 100 Hz
    assert {len(f[2]) for f in frames} == {4} and {f[1] for f in frames} == {"world"}
    assert ros2["markers"]["received"] >= 1, ros2["markers"]


def test_the_radio_machine_s_router_restarted_under_a_hover_lands_the_swarm_and_everything_reconnects(
        deployment: Deployment) -> None:
    seen = deployment.seen
    assert set(seen["hover"].values()) == {m.DroneState.FLYING} and seen["restarted"] == 0, seen
    assert set(seen["after_restart"].values()) == {m.DroneState.LANDED}, seen["after_restart"]
    assert all("landing" in r for r in seen["reasons_after_restart"].values()), seen["reasons_after_restart"]
    assert set(seen["healthy_again"].values()) == {"healthy"}, seen["healthy_again"]


def test_down_with_the_swarm_in_the_air_lands_it_within_the_grace_period(deployment: Deployment) -> None:
    seen = deployment.seen
    assert set(seen["hover_before_down"].values()) == {m.DroneState.FLYING}, seen["hover_before_down"]
    log = seen["radio_log"]
    assert seen["down"] == 0 and "landing them first" in log and "every drone is down" in log, log[-3000:]


def test_the_radio_bridge_in_its_container_has_its_real_time_class_or_says_why_not(deployment: Deployment) -> None:
    said = [line for line in deployment.seen["radio_log"].splitlines() if "radio: " in line and "priority" in line]
    assert said and ("real-time priority 30" in said[0] or "CAP_SYS_NICE is held" in said[0]), said
    print(said[0])


def test_the_recording_is_whole_and_nothing_is_left_behind(deployment: Deployment) -> None:
    recordings = sorted(deployment.runs.glob("*.mcap"))
    assert len(recordings) == 1, recordings
    frames = sum(1 for r in read_records(recordings[0]) if r.topic.endswith("/frame"))
    assert frames > 1000, frames  # the whole session's mocap frames, the file closed cleanly on down
    assert deployment.seen["left"] == [], deployment.seen["left"]
    assert deployment.seen["engine_left"] == [], deployment.seen["engine_left"]
