"""Issue 24, the short load campaign: the gate flown beside a 16-run sweep on every core (make load flies ten
beside each of four loads and prints the figures; the three-pages test in test_dashboard_browser.py is the
browser's load)."""

from __future__ import annotations

import subprocess

from swarmpath.bench.load_campaign import cpu_times, fly_beside, steal_share


def load_processes() -> list[str]:
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout.splitlines()
    return [p for p in ps if "swarmpath.bench.load" in p or "swarmpath sweep" in p or "swarmpath-offline" in p]


def test_the_gate_holds_beside_a_sweep_on_every_core_and_the_load_is_gone_after() -> None:
    flight = fly_beside("sweep")
    t = flight.timing
    assert t, f"the flight gave no timing: {flight}"
    print(f"beside a sweep: exit {flight.code}, setpoint p99 {1e3 * t['setpoint_latency_p99_s']:.1f} ms, pose p99 "
          f"{1e3 * t['pose_latency_p99_s']:.1f} ms, longest gaps {1e3 * t['setpoint_gap_max_s']:.0f} / "
          f"{1e3 * t['pose_gap_max_s']:.0f} ms, {flight.steal:.0%} of the CPU stolen by the hypervisor")
    assert flight.code == 0 and flight.safety_events == 0, flight
    assert t["statuses"] >= 10
    assert load_processes() == []


def test_the_stolen_share_is_read_from_the_kernels_accounting() -> None:
    before = cpu_times()
    assert len(before) >= 8
    after = list(before)
    after[0] += 60
    after[7] += 40  # 40 of 100 ticks stolen
    assert steal_share(before, after) == 0.4
    assert steal_share(before, before) == 0.0
