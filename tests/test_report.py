"""``swarmpath report``: summaries of recordings, APE between flights, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

from shared.keys import Keys
from shared.mcap_writer import McapRecorder
from tests.conftest import SCENARIOS, gate_scenario, run_cli


def test_report_matches_the_experiment_and_a_flight_has_no_error_against_itself(tmp_path: Path) -> None:
    record = tmp_path / "a.mcap"
    exp = run_cli("experiment", str(SCENARIOS / "obstacles.yaml"), "--json", "--record", str(record))
    rep = run_cli("report", str(record), "--json", "--compare", str(record), "--plot", str(tmp_path / "a.png"))
    assert rep.returncode == 0, rep.stderr
    summary = json.loads(rep.stdout)
    compare = summary.pop("compare")
    assert summary == json.loads(exp.stdout)
    assert compare["total_ape_percent"] == 0.0 and set(compare["ape_percent"]) == {"cf1", "cf2", "cf3", "cf4"}
    assert (tmp_path / "a.png").stat().st_size > 10_000


def test_different_methods_differ(tmp_path: Path) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    run_cli("experiment", str(SCENARIOS / "cluttered.yaml"), "--record", str(a))
    run_cli("experiment", str(SCENARIOS / "cluttered.yaml"), "--method", "apf", "--record", str(b))
    out = json.loads(run_cli("report", str(a), "--compare", str(b), "--json").stdout)
    assert out["compare"]["total_ape_percent"] > 1.0


def test_bad_inputs_get_one_line_and_exit_2(tmp_path: Path) -> None:
    missing = run_cli("report", str(tmp_path / "none.mcap"))
    assert missing.returncode == 2 and missing.stderr.strip().endswith("none.mcap: no such file")
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not an mcap file at all")
    bad = run_cli("report", str(garbage), "--scenario", str(SCENARIOS / "gate.yaml"))
    assert bad.returncode == 2 and "not a readable MCAP file" in bad.stderr and "Traceback" not in bad.stderr
    bare = tmp_path / "bare.mcap"
    McapRecorder(bare, Keys()).close()
    no_scenario = run_cli("report", str(bare))
    assert no_scenario.returncode == 2 and "pass --scenario" in no_scenario.stderr


def test_a_run_stopped_as_it_started_has_no_pair_distance_and_no_collision() -> None:
    """No sample after the start (Ctrl-C at once): nothing measured, so nothing reported as 0 m apart."""
    import numpy as np

    from swarmpath.analysis.summary import Trajectories, format_summary, summarize

    empty = Trajectories(ids=["cf1", "cf2", "cf3", "cf4"], times=np.zeros(0), positions=np.zeros((4, 0, 3)))
    summary = summarize(empty, gate_scenario())
    assert summary["collisions"] == 0 and summary["pairs"] == {} and summary["reached_goal"] is False
    assert "0 collision(s)" in format_summary({**summary, "recording": "r.mcap"})
