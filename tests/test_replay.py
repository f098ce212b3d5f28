"""Replay planning (pure) and the replay command's flag checks."""

from __future__ import annotations

from pathlib import Path

from shared.mcap_reader import Record
from swarmpath.replay import ReplayPlan, parse_remap
from tests.conftest import SCENARIOS, run_cli

RECORDS = [Record(topic, int(t * 1e9), bytes([i])) for i, (topic, t) in enumerate([
    ("swarm/leader/state", 10.0), ("swarm/drone/cf1/pose", 10.5), ("swarm/drone/cf1/setpoint", 11.0),
    ("swarm/drone/cf2/pose", 12.0), ("swarm/cmd", 13.0)])]


def test_timing_is_relative_to_the_first_message_sent() -> None:
    plan = ReplayPlan(RECORDS, start_s=1.0, end_s=2.5)
    assert [(t, k) for t, k, _ in plan.messages()] == [(0.0, "swarm/drone/cf1/setpoint"),
                                                       (1.0, "swarm/drone/cf2/pose")]


def test_topic_globs_excludes_and_remaps() -> None:
    plan = ReplayPlan(RECORDS, topics=["swarm/drone/*/pose", "swarm/leader/*"], exclude=["*/cf2/*"],
                      remap=parse_remap(["swarm=lab"]))
    assert [(k, d) for _, k, d in plan.messages()] == [("lab/leader/state", b"\x00"), ("lab/drone/cf1/pose", b"\x01")]
    assert ReplayPlan(RECORDS, remap=[("swarm/drone", "x")]).key("swarm/dronex/a") == "swarm/dronex/a"


def test_bad_flags_exit_2(tmp_path: Path) -> None:
    assert run_cli("replay", str(tmp_path / "none.mcap")).returncode == 2
    record = tmp_path / "e.mcap"
    run_cli("experiment", str(SCENARIOS / "gate.yaml"), "--record", str(record))
    bad_rate = run_cli("replay", str(record), "--rate", "-1")
    assert bad_rate.returncode == 2 and "--rate must not be negative" in bad_rate.stderr
    bad_remap = run_cli("replay", str(record), "--remap", "nonsense")
    assert bad_remap.returncode == 2 and "expected OLD=NEW" in bad_remap.stderr
