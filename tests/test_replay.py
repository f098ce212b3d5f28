"""Replay planning (pure) and the replay command's flag checks."""

from __future__ import annotations

from pathlib import Path

from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import Record
from swarmpath.analysis.replay import ReplayPlan, Restamper, parse_remap
from tests.conftest import SCENARIOS, run_cli

RECORDS = [Record(topic, int(t * 1e9), bytes([i])) for i, (topic, t) in enumerate([
    ("swarm/leader/state", 10.0), ("swarm/drone/cf1/pose", 10.5), ("swarm/drone/cf1/setpoint", 11.0),
    ("swarm/drone/cf2/pose", 12.0), ("swarm/cmd", 13.0)])]


def test_timing_is_relative_to_the_first_message_sent() -> None:
    plan = ReplayPlan(RECORDS, start_s=1.0, end_s=2.5, include_control=True)
    assert [(t, k) for t, k, _ in plan.messages()] == [(0.0, "swarm/drone/cf1/setpoint"),
                                                       (1.0, "swarm/drone/cf2/pose")]


def test_topic_globs_excludes_and_remaps() -> None:
    plan = ReplayPlan(RECORDS, topics=["swarm/drone/*/pose", "swarm/leader/*"], exclude=["*/cf2/*"],
                      remap=parse_remap(["swarm=lab"]))
    assert [(k, d) for _, k, d in plan.messages()] == [("lab/leader/state", b"\x00"), ("lab/drone/cf1/pose", b"\x01")]
    assert ReplayPlan(RECORDS, remap=[("swarm/drone", "x")]).key("swarm/dronex/a") == "swarm/dronex/a"


def test_control_topics_are_left_out_unless_asked_for() -> None:
    """Finding 8: replay sent every topic by default, old takeoffs and setpoints onto a live bus."""
    assert [k for _, k, _ in ReplayPlan(RECORDS).messages()] == [
        "swarm/leader/state", "swarm/drone/cf1/pose", "swarm/drone/cf2/pose"]
    assert len(list(ReplayPlan(RECORDS, include_control=True).messages())) == 5
    lab = [Record("lab/cmd", 0, b""), Record("swarm/cmd", 1, b"")]
    assert [k for _, k, _ in ReplayPlan(lab, namespace="lab").messages()] == ["swarm/cmd"]


def test_restamping_keeps_spacing_exactly_and_lands_on_the_replay_clock() -> None:
    keys = Keys("swarm")
    recorded = [m.Pose(stamp_ns=10**18 + k * 10_000_001, seq=k, position=(0.0, 0.0, 1.0),
                       orientation=(0.0, 0.0, 0.0, 1.0)) for k in range(3)]
    restamp = Restamper(keys, first_log_ns=10**18 + 500, origin_ns=5 * 10**18, rate=1.0)
    moved = [m.decode(m.Pose, restamp("swarm/drone/cf1/pose", m.encode(p))) for p in recorded]
    assert [p.stamp_ns - q.stamp_ns for p, q in zip(moved, recorded, strict=True)] == [4 * 10**18 - 500] * 3
    assert [p.position for p in moved] == [p.position for p in recorded]
    halved = Restamper(keys, first_log_ns=10**18, origin_ns=0, rate=2.0)
    assert m.decode(m.Pose, halved("swarm/drone/cf1/pose", m.encode(recorded[2]))).stamp_ns == 10_000_001
    assert restamp("swarm/unknown", b"junk") == b"junk"


def test_bad_flags_exit_2(tmp_path: Path) -> None:
    assert run_cli("replay", str(tmp_path / "none.mcap")).returncode == 2
    record = tmp_path / "e.mcap"
    run_cli("experiment", str(SCENARIOS / "gate.yaml"), "--record", str(record))
    bad_rate = run_cli("replay", str(record), "--rate", "-1")
    assert bad_rate.returncode == 2 and "--rate must not be negative" in bad_rate.stderr
    bad_remap = run_cli("replay", str(record), "--remap", "nonsense")
    assert bad_remap.returncode == 2 and "expected OLD=NEW" in bad_remap.stderr
