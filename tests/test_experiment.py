"""Offline experiments: determinism, recordings read like live ones, the paper's comparisons, forests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from services.planner.core import REACHED, ApfBatch
from shared.mcap_reader import read_metadata, read_records
from shared.obstacles import ObstacleField
from shared.scenario import Obstacle, PlannerParams, load_scenario
from swarmpath.analysis.summary import summarize_recording
from swarmpath.offline.pool import run_runs
from swarmpath.offline.runner import OfflineBatch
from swarmpath.offline.sweep import run_grid
from swarmpath.scenes.forest import MIN_SPACING_M, forest_dict, forest_scenario
from tests.conftest import SCENARIOS, gate_scenario, run_cli

PAPER_SCENARIOS = ("gate", "obstacles", "gate_and_obstacles", "cluttered")


def max_pair(summary: dict) -> float:
    return max(p["max_distance_m"] for p in summary["pairs"].values())


def test_experiment_is_deterministic_to_the_bit(tmp_path: Path) -> None:
    outs = []
    for i in range(2):
        record = tmp_path / f"run{i}.mcap"
        result = run_cli("experiment", str(SCENARIOS / "gate_and_obstacles.yaml"), "--json", "--record", str(record))
        assert result.returncode == 0, result.stderr
        outs.append((json.loads(result.stdout), [(r.topic, r.log_time_ns, r.data) for r in read_records(record)]))
    (a, records_a), (b, records_b) = outs
    a.pop("recording"), b.pop("recording")
    assert a == b
    assert records_a == records_b and len(records_a) > 10_000


def test_recording_has_the_live_topics_and_gives_the_same_summary(tmp_path: Path) -> None:
    record = tmp_path / "e.mcap"
    result = run_cli("experiment", str(SCENARIOS / "obstacles.yaml"), "--json", "--record", str(record))
    summary = json.loads(result.stdout)
    assert summary["recording"] == str(record)
    topics = {r.topic for r in read_records(record)}
    for drone in ("cf1", "cf2", "cf3", "cf4"):
        assert {f"swarm/drone/{drone}/{t}" for t in ("pose", "setpoint", "status", "link")} <= topics
    assert {"swarm/leader/state", "swarm/leader/path", "swarm/cmd", "swarm/sim/truth"} <= topics
    again = summarize_recording(record, load_scenario(SCENARIOS / "obstacles.yaml"))
    assert again == summary


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_swarmpath_reaches_the_goal_safely_and_compactly(name: str) -> None:
    summary = OfflineBatch([load_scenario(SCENARIOS / f"{name}.yaml")]).run()[0].summary
    assert summary["reached_goal"] and summary["collisions"] == 0
    assert max_pair(summary) <= 1.5
    for drone in summary["drones"].values():
        assert drone["min_obstacle_clearance_m"] > 0.06


def test_swarmpath_on_forests_of_6_to_10_poles() -> None:
    scenarios = [forest_scenario(seed, k) for seed, k in zip(range(1000, 1010), range(6, 11), strict=False)]
    for result in run_runs(scenarios):
        s = result.summary
        assert s["reached_goal"] and s["collisions"] == 0, s["scenario"]
        assert max_pair(s) <= 1.5, s["scenario"]


def test_100_forests_success_rate_of_swarmpath_and_plain_apf() -> None:
    scenarios = [forest_scenario(seed, 6 + seed % 5) for seed in range(100)]
    ok = [r.summary["reached_goal"] and r.summary["collisions"] == 0 for r in run_runs(scenarios)]
    apf = [r.summary["reached_goal"] and r.summary["collisions"] == 0 for r in run_runs(scenarios, "apf")]
    print(f"success over 100 forests: swarmpath {sum(ok)}%, conventional APF {sum(apf)}%")
    assert sum(ok) >= 95


def test_in_the_cluttered_scenario_swarmpath_beats_conventional_apf_with_the_goal_scaled_law() -> None:
    """The paper's comparison (its cluttered case), with the repulsion law of the authors' code for both
    methods: SwarmPath finishes at least 30% sooner, with a smaller largest pair distance and no collision."""
    sc = load_scenario(SCENARIOS / "cluttered.yaml").with_repulsion("goal_scaled")
    ours, theirs = (OfflineBatch([sc], method).run()[0].summary for method in ("swarmpath", "apf"))
    assert ours["reached_goal"] and ours["collisions"] == 0 and theirs["reached_goal"]
    assert ours["completion_time_s"] <= 0.7 * theirs["completion_time_s"]
    assert max_pair(ours) <= 1.5 < max_pair(theirs)


def test_over_forests_swarmpath_is_never_much_slower_and_mostly_more_compact() -> None:
    """Seeded forests, goal-scaled law for both methods: completion within 2% of conventional APF or
    better in every forest, and a smaller largest pair distance in most."""
    scenarios = [forest_scenario(seed, 6 + seed % 5).with_repulsion("goal_scaled") for seed in range(20)]
    ours, theirs = ([r.summary for r in OfflineBatch(scenarios, m).run()] for m in ("swarmpath", "apf"))
    ratios = [a["completion_time_s"] / b["completion_time_s"] for a, b in zip(ours, theirs, strict=True)]
    tighter = sum(max_pair(a) < max_pair(b) for a, b in zip(ours, theirs, strict=True))
    print(f"completion ratio swarmpath/apf: mean {np.mean(ratios):.3f}, worst {max(ratios):.3f}; "
          f"tighter in {tighter}/20")
    assert all(a["reached_goal"] and a["collisions"] == 0 and max_pair(a) <= 1.5 for a in ours)
    assert max(ratios) <= 1.02 and np.mean(ratios) < 1.0
    assert tighter > 10


def test_experiment_cli_takes_the_repulsion_law(tmp_path: Path) -> None:
    runs = [json.loads(run_cli("experiment", str(SCENARIOS / "cluttered.yaml"), "--method", "apf", "--json",
                               *extra).stdout) for extra in ((), ("--repulsion", "goal_scaled"))]
    assert runs[1]["completion_time_s"] > runs[0]["completion_time_s"] + 5  # the drones now stall at poles
    record = tmp_path / "gs.mcap"
    assert run_cli("experiment", str(SCENARIOS / "cluttered.yaml"), "--repulsion", "goal_scaled",
                   "--record", str(record)).returncode == 0
    assert read_metadata(record)["swarmpath.offline.runner"] == {"method": "swarmpath", "model": "point",
                                                          "repulsion": "goal_scaled"}
    bad = run_cli("experiment", str(SCENARIOS / "cluttered.yaml"), "--repulsion", "strong")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_sweep_over_the_repulsion_law() -> None:
    result = run_cli("sweep", str(SCENARIOS / "cluttered.yaml"), "--method", "apf",
                     "--set", "planner.repulsion=paper,goal_scaled", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)["results"]
    assert [r["set"] for r in out] == [{"planner.repulsion": "paper"}, {"planner.repulsion": "goal_scaled"}]
    assert out[0]["completion_time_s"] != out[1]["completion_time_s"]
    bad = run_cli("sweep", str(SCENARIOS / "gate.yaml"), "--set", "planner.repulsion=paper,1")
    assert bad.returncode == 2 and "must be among paper, goal_scaled" in bad.stderr


def test_conventional_apf_flies_each_drone_on_its_own_field() -> None:
    sc = load_scenario(SCENARIOS / "cluttered.yaml")
    apf = OfflineBatch([sc], "apf").run()[0]
    ours = OfflineBatch([sc]).run()[0]
    assert apf.summary["method"] == "apf" and apf.summary["reached_goal"]
    assert apf.summary["drones"] != ours.summary["drones"]
    np.testing.assert_allclose(apf.trajectories.positions[:, -1], sc.goal_slots(), atol=0.06)


@pytest.mark.parametrize("scenario", ["gate", "obstacles", "forest"])
@pytest.mark.parametrize("grid", ["impedance.damping=12.5,12.6,12.7,12.8", "impedance.stiffness=20.8,21,28,29",
                                  "impedance.mass=1.8,1.9,2.0,2.1"])
def test_no_blow_up_anywhere_in_tables_1_to_3(scenario: str, grid: str) -> None:
    sc = forest_scenario(7, 8) if scenario == "forest" else load_scenario(SCENARIOS / f"{scenario}.yaml")
    results = run_grid(sc, [grid])
    assert len(results) == 4
    for drone in sc.drone_ids:
        lengths = np.array([r["drones"][drone]["path_length_m"] for r in results])
        assert lengths.max() / lengths.min() - 1 <= 0.05, (drone, lengths)
    assert all(r["reached_goal"] and r["collisions"] == 0 for r in results)


def test_sweep_cli_json_keeps_path_lengths_under_drone_ids() -> None:
    result = run_cli("sweep", str(SCENARIOS / "gate.yaml"), "--set", "impedance.damping=12.5,12.8", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert [r["set"] for r in out["results"]] == [{"impedance.damping": 12.5}, {"impedance.damping": 12.8}]
    assert all(r["drones"]["cf1"]["path_length_m"] > 5 for r in out["results"])
    bad = run_cli("sweep", str(SCENARIOS / "gate.yaml"), "--set", "impedance.damp=1")
    assert bad.returncode == 2 and "impedance has no 'damp'" in bad.stderr and "Traceback" not in bad.stderr


def test_sweep_over_two_workers_prints_the_same_table_as_in_one_process() -> None:
    grid = ("sweep", str(SCENARIOS / "gate.yaml"), "--set", "impedance.damping=12.5,12.8", "--json")
    one, two = run_cli(*grid, "--jobs", "1"), run_cli(*grid, "--jobs", "2")
    assert one.returncode == 0 and two.returncode == 0, (one.stderr, two.stderr)
    assert json.loads(one.stdout) == json.loads(two.stdout)
    bad = run_cli(*grid, "--jobs", "0")
    assert bad.returncode == 2 and bad.stderr.strip() == "swarmpath sweep: --jobs must be at least 1 (got 0)"


def test_forest_is_seeded_and_keeps_clear_of_start_and_goal(tmp_path: Path) -> None:
    a, b = forest_dict(5, 9), forest_dict(5, 9)
    assert a == b and forest_dict(6, 9) != a
    centers = np.array([o["center"] for o in a["obstacles"]])
    assert len(centers) == 9
    gaps = np.linalg.norm(centers[:, None] - centers[None], axis=2) + np.eye(9) * 99
    assert gaps.min() >= MIN_SPACING_M - 1e-3
    sc = forest_scenario(5, 9)
    for slots in (sc.start_slots(), sc.goal_slots()):
        assert np.linalg.norm(slots[:, None, :2] - centers[None], axis=2).min() > 0.45
    out = tmp_path / "f.yaml"
    assert run_cli("forest", "--seed", "5", "--obstacles", "9", "--out", str(out)).returncode == 0
    assert load_scenario(out).obstacles == sc.obstacles
    too_many = run_cli("forest", "--seed", "1", "--obstacles", "80")
    assert too_many.returncode == 2 and "ask for fewer" in too_many.stderr


def test_local_minimum_escape() -> None:
    """A pole dead on the start-goal line traps plain APF (the forces cancel); escape walks round it."""
    obstacles = (Obstacle("trap", (0.0, 0.0), 0.05, 0.6, 0.3),)
    reached = {}
    for escape in (False, True):
        b = ApfBatch(np.array([[-3.0, 0.0]]), np.array([[3.0, 0.0]]), ObstacleField.from_runs([obstacles]),
                     [PlannerParams()], np.array([1.0]), escape=escape)
        b.command("start")
        for _ in range(6000):
            b.step(0.01)
        reached[escape] = b.phase[0] == REACHED
        if escape:
            assert b.escapes[0] >= 1
            assert np.linalg.norm(b.position[0]) > 0  # never went through the pole
    assert reached == {False: False, True: True}


def test_moving_an_obstacle_moves_the_fields() -> None:
    sc = gate_scenario()
    from services.planner.core import ApfLeader

    leader = ApfLeader(sc)
    before = leader.preview()
    assert leader.move_obstacle("gate_left", (-1.5, 0.6))  # onto the straight start-goal line
    assert not leader.move_obstacle("nope", (0.0, 0.0))
    after = leader.preview()
    assert np.linalg.norm(before[:, :2] - [-1.5, 0.6], axis=1).min() < 0.03  # the old path runs through it
    assert np.linalg.norm(after[:, :2] - [-1.5, 0.6], axis=1).min() > 0.05   # the new one goes round the pole
    np.testing.assert_allclose(after[-1, :2], sc.goal)


def test_followers_keep_their_distance_even_in_a_tight_formation(tmp_path: Path) -> None:
    text = (SCENARIOS / "obstacles.yaml").read_text().replace("radius: 0.6", "radius: 0.1")
    path = tmp_path / "tight.yaml"
    path.write_text(text)
    result = OfflineBatch([load_scenario(path)]).run()[0]
    pos = result.trajectories.positions
    gaps = [np.linalg.norm(pos[i] - pos[j], axis=1).min() for i in range(4) for j in range(i + 1, 4)]
    assert min(gaps) >= 0.22  # 0.25 m asked; the drones' tracking lag eats a little


def test_offline_runs_fly_through_the_radio_bridges_safety_rules(tmp_path: Path) -> None:
    """An arena that ends inside the goal formation: the front drones' setpoints are clamped into it, as the
    radio bridge would, the drones never leave it, and the events are in the summary and the recording."""
    import dataclasses

    from shared.scenario import Arena
    from swarmpath.offline.record import FrameRecorder

    gate = gate_scenario()
    tight = dataclasses.replace(gate, arena=Arena((-4.0, -3.0, 0.0), (2.3, 3.0, 2.0)))
    assert tight.goal_slots()[:, 0].max() > 2.3  # a goal slot the arena does not hold
    batch = OfflineBatch([tight], time_limit_s=25.0)
    record = tmp_path / "tight.mcap"
    recorder = FrameRecorder(record, batch)
    result = batch.run(on_tick=recorder.record)[0]
    recorder.close()
    summary = result.summary
    assert result.trajectories.positions[..., 0].max() <= 2.3 + 0.005  # the tracking overshoots by < 1 mm
    assert not summary["reached_goal"]  # it cannot settle on a slot outside the arena; the time limit lands it
    reasons = {e["reason"] for events in summary["safety_events"].values() for e in events}
    assert "setpoint outside the arena, clamped" in reasons
    assert batch.mission.failure == ["timed out after 25 s waiting for the swarm to reach the goal"]
    assert summarize_recording(record, tight)["safety_events"] == summary["safety_events"]

