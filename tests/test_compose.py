"""docker-compose.yml is validated (tests/test_compose_up.py runs it): against the Compose specification
(check-jsonschema's vendored copy), every SwarmPath command and healthcheck parses with its own flags, every
router and service names a file ``swarmpath secure init`` writes, and nothing publishes a port."""

from __future__ import annotations

import argparse
import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from swarmpath.live import commands
from swarmpath.secure.certificates import init
from tests.conftest import ROOT

COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]
ENTRY_POINTS = {"swarmpath-planner": "services.planner", "swarmpath-follower": "services.follower",
                "swarmpath-mocap": "services.mocap_bridge", "swarmpath-radio": "services.radio_bridge",
                "swarmpath-dashboard": "services.dashboard", "swarmpath-ros2": "services.ros2_bridge"}
LAB = "/etc/swarmpath/lab/"
HOSTS = {"mocap": "10.0.0.2", "radio": "10.0.0.3", "ws": "10.0.0.4"}  # as the file's header says to init


def test_the_file_follows_the_compose_specification() -> None:
    result = subprocess.run([str(Path(sys.executable).with_name("check-jsonschema")), "--builtin-schema",
                             "vendor.compose-spec", str(ROOT / "docker-compose.yml")], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_router_override_runs_our_router_on_the_same_config_files() -> None:
    """docker-compose.router.yml, for a lab that cannot pull eclipse/zenoh: each router the file has, from our
    image, with the config file the official image is given."""
    override = yaml.safe_load((ROOT / "docker-compose.router.yml").read_text())["services"]
    assert set(override) == {n for n in SERVICES if n.startswith("router")}
    for name, service in override.items():
        assert service["image"] == "swarmpath:latest"
        assert service["command"] == ["swarmpath", "router", "--zenoh-config", SERVICES[name]["command"][1]]
    merged = subprocess.run(["docker-compose", "-f", "docker-compose.yml", "-f", "docker-compose.router.yml",
                             "--profile", "radio", "config", "-q"], cwd=ROOT, capture_output=True, text=True,
                            timeout=60) if shutil.which("docker-compose") else None
    assert merged is None or merged.returncode == 0, merged.stderr


@pytest.mark.parametrize("name", [n for n in SERVICES if not n.startswith("router")])
def test_each_service_command_parses_with_its_own_flags(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    command = SERVICES[name]["command"]
    if command[0] == "swarmpath-ros2":
        pytest.importorskip("rclpy", reason="ROS 2 is an extra: make test installs it (pip install '.[ros2]')")
    module = importlib.import_module(ENTRY_POINTS[command[0]] + ".__main__")
    seen = {}
    monkeypatch.setattr(module, "run_service", lambda service, args, make: seen.setdefault("args", args) and 0)
    assert module.main(command[1:]) == 0
    assert seen["args"].zenoh_config.startswith(LAB) and seen["args"].scenario.startswith("/etc/swarmpath/")


@pytest.mark.parametrize("name", [n for n in SERVICES if "healthcheck" in SERVICES[n]])
def test_each_healthcheck_asks_the_status_queryable_for_its_own_service(name: str) -> None:
    test = SERVICES[name]["healthcheck"]["test"]
    assert test[:3] == ["CMD", "swarmpath", "status"]
    parser = argparse.ArgumentParser()
    commands.add_status_args(parser)
    args = parser.parse_args(test[3:])
    assert args.require == [name] and args.zenoh_config == LAB + "operator.json5"


def test_every_machine_has_its_router_and_every_file_named_is_one_secure_init_writes(tmp_path: Path) -> None:
    written = {p.name for p in init(tmp_path / "lab", HOSTS)}
    profiles = {}
    for name, service in SERVICES.items():
        assert service["network_mode"] == "host" and "ports" not in service, name
        assert "/etc/swarmpath:/etc/swarmpath:ro" in service["volumes"], name
        (profile,) = service["profiles"]
        profiles.setdefault(profile, []).append(name)
        argv = service["command"] + service.get("healthcheck", {}).get("test", [])
        for arg in argv:
            if arg.startswith(LAB):
                assert arg.removeprefix(LAB) in written, (name, arg)
        if name.startswith("router"):
            assert service["image"].startswith("eclipse/zenoh:") and service["command"][0] == "-c"
    assert {p: sorted(n for n in names if n.startswith("router")) for p, names in profiles.items()} == {
        "mocap": ["router-mocap"], "radio": ["router-radio"], "workstation": ["router-ws"], "ros2": []}
    assert SERVICES["ros2"]["depends_on"] == ["router-ws"]  # the ROS 2 bridge runs on the workstation
