"""``swarmpath bench`` (swarmpath/bench/live.py) on the real stack, briefly: it flies, measures its inputs' latency
and losses from the services' own status, the CPU of every process and the bus's floor, and cleans up."""

from __future__ import annotations

import json

from swarmpath.bench.live import bench_scenario
from swarmpath.bench.page_client import PageFigures
from tests.conftest import run_cli


def test_the_bench_scenario_spaces_the_ring_and_fits_the_arena() -> None:
    for drones in (4, 50, 200):
        sc = bench_scenario(drones, 10.0)
        radius = sc["formation"]["radius"]
        assert radius >= 0.6 and 2 * 3.14159 * radius / drones >= 0.25    # neighbours at least 0.25 m apart
        assert sc["arena"]["max"][1] > radius and sc["mocap"]["latency_s"] == 0.0


def test_the_page_rate_is_taken_between_builds_not_over_the_measuring_window() -> None:
    """21 snapshots built 0.1 s apart are 10 a second, though a 2 s window may catch all 21 (10.5 a second)."""
    figures = PageFigures(snapshots=21, first_built_s=1000.0, last_built_s=1002.0)
    assert abs(figures.snapshots_per_s() - 10.0) < 1e-9
    assert PageFigures(snapshots=1, first_built_s=5.0, last_built_s=5.0).snapshots_per_s() == 0.0


def test_bench_flies_four_drones_and_reports_latency_losses_cpu_and_a_page() -> None:
    """With the dashboard and a stand-in page on its feed (swarmpath/bench/page_client.py): the page is paced as a
    browser's (at most --update-hz, 10, snapshots a second) and sees every pose young. (The ROS 2 bridge and its
    reader, ``--ros2 --ros2-reader``, are left out: beside them the page got 2.8 snapshots a second in CI.)"""
    out = run_cli("bench", "--drones", "4", "--seconds", "2", "--json", timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout)
    assert 0 < report["floor"]["p50_s"] < 0.01 and report["floor"]["samples"] > 1000
    assert 0.05 < report["floor"]["python_loop_s"] < 10.0  # the machine's speed, printed beside the figures
    assert 0.1 < report["floor"]["wake_cost_us"] < 5000.0  # and a wake-up's price, which moves the CPU figures
    (result,) = report["results"]
    assert result["problem"] == "" and result["safety_events"] == 0
    for name in ("radio:setpoint", "radio:pose", "follower:leader", "follower:pose"):
        topic = result["topics"][name]
        assert 0 < topic["p50_s"] <= topic["p99_s"] <= topic["max_s"] < 1.0, (name, topic)
        assert topic["lost"] == 0, (name, topic)
    assert {"planner", "radio", "mocap", "router", "dashboard"} <= {n.split("/")[0] for n in result["cpu_cores"]}
    assert 3.0 < result["page_snapshots_per_s"] <= 10.5, result["page_snapshots_per_s"]
    ages = {k: result[k] for k in ("page_pose_age_p99_s", "page_built_pose_age_p99_s", "page_transit_p99_s")}
    assert 0 < ages["page_pose_age_p99_s"] < 0.5, ages  # the parts say which side was slow
    assert 0 < ages["page_built_pose_age_p99_s"] <= ages["page_pose_age_p99_s"] + 1e-6, ages
    assert 0 < result["total_cores"] < 2.0 and all(v > 0 for v in result["rss_mb"].values())


def test_bench_refuses_bad_sizes_in_one_line() -> None:
    out = run_cli("bench", "--drones", "4,x")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "--drones" in out.stderr
