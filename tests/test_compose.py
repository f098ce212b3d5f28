"""docker-compose.yml is validated, not run (no Docker engine here): every service's command parses with
that service's own flags, and every file it names exists in the image."""

from __future__ import annotations

import importlib

import pytest
import yaml

from tests.conftest import ROOT

COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
ENTRY_POINTS = {"swarmpath-planner": "services.planner", "swarmpath-follower": "services.follower",
                "swarmpath-mocap": "services.mocap_bridge", "swarmpath-radio": "services.radio_bridge",
                "swarmpath-dashboard": "services.dashboard"}


@pytest.mark.parametrize("name", [n for n in COMPOSE["services"] if n != "router"])
def test_each_service_command_parses_with_its_own_flags(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    command = COMPOSE["services"][name]["command"]
    module = importlib.import_module(ENTRY_POINTS[command[0]] + ".__main__")
    seen = {}
    monkeypatch.setattr(module, "run_service", lambda service, args, make: seen.setdefault("args", args) and 0)
    assert module.main(command[1:]) == 0
    scenario = getattr(seen["args"], "scenario", None)
    assert scenario is None or (ROOT / scenario).is_file()
