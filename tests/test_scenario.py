"""The scenario loader: the shipped files load; every bad file gets one clear line and exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from shared.scenario import ScenarioError, load_scenario
from tests.conftest import SCENARIOS, gate_scenario, run_cli

GOOD = {
    "name": "t", "drones": 4, "altitude": 1.0, "start": [-3.0, 1.5], "goal": [2.0, -1.5],
    "formation": {"radius": 0.6, "rotation_deg": 0},
    "obstacles": [{"name": "p1", "center": [-0.12, 0.65], "radius": 0.05, "r_apf": 0.32, "r_imp": 0.26}],
}


def write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


@pytest.mark.parametrize("name", ["gate", "obstacles", "gate_and_obstacles", "cluttered"])
def test_shipped_scenarios_load(name: str) -> None:
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    assert sc.name == name
    assert sc.drone_ids == ("cf1", "cf2", "cf3", "cf4")


def test_gate_matches_the_paper() -> None:
    sc = gate_scenario()
    assert [o.center for o in sc.obstacles] == [(-0.12, 0.65), (-0.88, -0.65)]
    assert sc.start == (-3.0, 1.5) and sc.goal == (2.0, -1.5)
    assert (sc.impedance.mass, sc.impedance.damping, sc.impedance.stiffness) == (1.9, 12.6, 20.88)


def test_formation_slots_follow_the_documented_formula() -> None:
    sc = gate_scenario()
    slots = sc.slot_offsets()
    np.testing.assert_allclose(slots[0], [-0.6, 0.0, 0.0], atol=1e-12)   # a = 0
    np.testing.assert_allclose(slots[1], [0.0, 0.6, 0.0], atol=1e-12)    # a = pi/2: (-R cos a, R sin a)
    np.testing.assert_allclose(np.linalg.norm(slots, axis=1), 0.6)


def test_drone_id_list_and_defaults(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, {**GOOD, "drones": ["a1", "b2"]}))
    assert sc.drone_ids == ("a1", "b2")
    assert sc.planner.speed == 0.4 and sc.planner.rate_hz == 100
    assert sc.arena.min[0] < -3.0 and sc.arena.max[0] > 2.0


@pytest.mark.parametrize(("change", "field"), [
    ({"name": None}, "name"),
    ({"drones": "four"}, "drones"),
    ({"drones": 0}, "drones"),
    ({"drones": ["cf1", "cf1"]}, "drones"),
    ({"drones": ["bad id"]}, "drones[0]"),
    ({"altitude": -1}, "altitude"),
    ({"altitude": "high"}, "altitude"),
    ({"start": [1.0]}, "start"),
    ({"goal": [1.0, "x"]}, "goal[1]"),
    ({"start": [-0.12, 0.65]}, "start"),
    ({"formation": {"radius": -1}}, "formation.radius"),
    ({"formation": {"shape": "v"}}, "formation.shape"),
    ({"obstacles": [{"name": "p", "center": [0, 0], "radius": 0.05, "r_apf": 0.3}]}, "obstacles[0].r_imp"),
    ({"obstacles": [{"name": "p", "center": [0, 0], "radius": 0.5, "r_apf": 0.3, "r_imp": 0.6}]},
     "obstacles[0].r_apf"),
    ({"planner": {"speed": 0}}, "planner.speed"),
    ({"planner": {"repulsion": "khatib"}}, "planner.repulsion"),
    ({"planner": {"speed": "paper"}}, "planner.speed"),
    ({"impedance": {"mass": -1.9}}, "impedance.mass"),
    ({"arena": {"min": [0, 0, 0], "max": [1, 1, 1]}}, "start"),
    ({"colour": "red"}, "colour"),
])
def test_bad_fields_name_the_field(tmp_path: Path, change: dict, field: str) -> None:
    path = write(tmp_path, {**GOOD, **change})
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: {field}:")


def test_missing_key_and_broken_yaml(tmp_path: Path) -> None:
    data = dict(GOOD)
    del data["goal"]
    with pytest.raises(ScenarioError, match="goal: missing"):
        load_scenario(write(tmp_path, data))
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(write(tmp_path, "name: [unclosed"))
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.yaml")


def test_cli_reports_a_bad_scenario_in_one_line_with_exit_2(tmp_path: Path) -> None:
    path = write(tmp_path, {**GOOD, "altitude": "high"})
    result = run_cli("run", str(path), "--json")
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "altitude" in lines[0] and str(path) in lines[0]
    assert "Traceback" not in result.stderr


def test_planner_repulsion_law_is_read_and_defaults_to_the_papers(tmp_path: Path) -> None:
    assert load_scenario(write(tmp_path, GOOD)).planner.repulsion == "paper"
    chosen = load_scenario(write(tmp_path, {**GOOD, "planner": {"repulsion": "goal_scaled", "k_rep": 0.5}}))
    assert chosen.planner.repulsion == "goal_scaled" and chosen.planner.k_rep == 0.5


@pytest.mark.parametrize(("text", "problem"), [
    ("name: x\ndrones: 4\naltitude: " + "9" * 400 + "\nstart: [0, 0]\ngoal: [1, 1]\n", "altitude: number out of range"),
    ("name: x\ndrones: 4\naltitude: 1\nstart: [0, 0]\ngoal: [1, 1]\nextra: " + "[" * 5000 + "]" * 5000 + "\n",
     "nested too deeply"),
    ("name: x\ndrones: 4\naltitude: 1\nstart: [0, 0]\ngoal: [1, 1]\nplanner: {rate_hz: 1.0e-300}\n",
     "planner.rate_hz: must be at least 10"),
    ("name: x\ndrones: 4\naltitude: 1\nstart: [0, 0]\ngoal: [1, 1]\nimpedance: {stiffness: 1.0e+300}\n",
     "impedance.stiffness: must be at most"),
    ("name: x\ndrones: 4\naltitude: 1\nstart: [1.0e+300, 0]\ngoal: [1, 1]\n", "start[0]: must be at most 1000"),
    ("name: x\ndrones: 4\naltitude: 1\nstart: [0, 0]\ngoal: [1, 1]\nmocap: {seed: " + "1" * 30 + "}\n",
     "mocap.seed: number out of range"),
    (b"\xff\xfe not text", "not UTF-8"),
])
def test_hostile_files_get_one_line_naming_the_problem(tmp_path: Path, text: str | bytes, problem: str) -> None:
    """Finding 6: a 400-digit integer or a deeply nested scenario raised OverflowError / RecursionError;
    rate_hz 1e-300 was accepted."""
    path = tmp_path / "s.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert problem in message and "\n" not in message and len(message) < 400, message


def test_a_hostile_scenario_stored_in_a_recording_gets_one_line_from_report(tmp_path: Path) -> None:
    from mcap.writer import Writer

    from tests.conftest import run_cli

    path = tmp_path / "r.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_metadata("swarmpath.scenario", {"yaml": "name: x\ndrones: " + "[" * 5000, "namespace": "swarm"})
        writer.finish()
    result = run_cli("report", str(path))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
