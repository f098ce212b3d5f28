"""Failure paths against the real firmware (tests/support/sitl_stack.py: ``swarmpath sitl``, the radio bridge on
``--backend cflib``, the mocap bridge on ``--source sim``), each from a fresh firmware, injected mid-hover:

- the mocap feed stops (its bridge killed): the radio bridge's rule lands the drone; the firmware's estimator,
  left with its IMU alone, holds it long enough for that landing;
- the link closes in flight (the radio bridge killed: no landing, no goodbye): under the high-level
  commander (take-off, hover) the drone hovers on by itself; under streamed setpoints (the mission) the
  firmware's watchdog cuts the motors, the drone falls, the supervisor locks, and ``check`` says to restart it;
- the setpoint stream stops for a second (the radio bridge frozen, link and all): past 0.5 s the firmware
  levels out; the bridge, hearing the link again, lands the drone before the firmware's 2 s cut-off.

What was measured is in docs/hardware.md, "Against the real firmware".
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

from tests.conftest import SCENARIOS
from tests.support.sitl_stack import SitlStack, built_firmware

LINE = SCENARIOS / "line.yaml"
HOVER_S = 2.0
LINK_LOST_WATCH_S = 5.0
FROZEN_S = 1.0
STREAMING_S = 1.0


@pytest.fixture(scope="module", autouse=True)
def firmware() -> Path:
    return built_firmware()


def hovering(stack: SitlStack) -> float:
    """Take off, hover ``HOVER_S``; the hover height [m]."""
    stack.command("takeoff")
    assert stack.wait_state("flying", 30), (stack.status[-3:], stack.lines[-10:])
    time.sleep(HOVER_S)  # the hover itself is what is measured against: the truth samples over these seconds
    return stack.height()


def test_mocap_lost_mid_hover_lands_the_drone_on_the_firmware_s_own_estimate(tmp_path: Path) -> None:
    with SitlStack(LINE, tmp_path) as stack:
        hover = hovering(stack)
        start_xy = stack.truth[-1][1].positions[0][:2].copy()
        t0 = time.monotonic()
        stack.services["mocap"].proc.send_signal(signal.SIGKILL)
        assert stack.wait_state("landed", 20), (stack.status[-3:], stack.lines[-10:])
        landed_s = time.monotonic() - t0
        heights = stack.heights_since(t0)
        end_xy = stack.truth[-1][1].positions[0][:2]
        stack.stop_services()
        after = json.loads(stack.check().stdout)
    print(f"mocap lost: landed {landed_s:.2f} s later, drifted {float(((end_xy - start_xy) ** 2).sum() ** 0.5):.3f} m, "
          f"highest {max(h for _, h in heights):.3f} m from a hover at {hover:.3f} m")
    assert any("mocap lost" in r for r in stack.reasons()), stack.reasons()
    assert 0.3 < hover < 0.7 and landed_s < 10.0
    assert max(h for _, h in heights) < hover + 0.2  # it came down, it did not climb away
    assert heights[-1][1] < 0.05  # on the ground
    assert float(((end_xy - start_xy) ** 2).sum() ** 0.5) < 0.5  # the IMU alone held it near where it was
    assert "locked" not in after["drones"]["cf1"]["supervisor"], after


def test_a_link_lost_under_the_high_level_commander_leaves_the_drone_hovering_on_its_own(tmp_path: Path) -> None:
    """Taking off, hovering before the mission, landing: the firmware's high-level commander makes its own
    setpoints, so its watchdog never fires when the link goes. The drone hovers on, its estimator fed by its
    IMU alone, until its battery ends it: a lab's reason to keep a hand on the kill switch."""
    with SitlStack(LINE, tmp_path) as stack:
        hover = hovering(stack)
        before = stack.position()
        stack.services["radio"].proc.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        time.sleep(LINK_LOST_WATCH_S)
        heights = stack.heights_since(t0)
        after = stack.position()
    drift = sum((a - b) ** 2 for a, b in zip(after, before, strict=True)) ** 0.5
    print(f"link lost under the high-level commander: {LINK_LOST_WATCH_S:.0f} s later still at "
          f"{heights[-1][1]:.3f} m (hover {hover:.3f} m), drifted {drift:.3f} m")
    assert min(h for _, h in heights) > hover - 0.2, (hover, min(heights))  # still up after the watch
    assert drift < 1.0, drift


def test_a_link_lost_while_streaming_drops_the_drone_and_check_says_restart_it(tmp_path: Path) -> None:
    """Under streamed setpoints (the mission), the firmware's watchdog levels it out after 0.5 s and cuts the
    motors after 2 s: the drone falls and the supervisor locks."""
    with SitlStack(LINE, tmp_path) as stack:
        hover = hovering(stack)
        stream = stack.stream_setpoints(stack.position())
        time.sleep(STREAMING_S)  # nothing on the bus says the radio bridge streams them: give it 50 setpoints
        stack.services["radio"].proc.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        deadline = t0 + 10.0
        while stack.height() > 0.02 and time.monotonic() < deadline:
            time.sleep(0.02)
        down_s = time.monotonic() - t0
        stream.set()
        stack.stop_services()
        after = stack.check()
    drone = json.loads(after.stdout)["drones"]["cf1"]
    print(f"link lost while streaming: on the ground {down_s:.2f} s later; check: {drone['problems']}")
    assert hover > 0.3 and stack.height() <= 0.02, stack.height()
    assert 1.5 < down_s < 4.0, down_s  # the watchdog's 2 s, then a fall of a few tenths of a second
    assert after.returncode == 1 and "locked" in drone["supervisor"], drone
    assert any("restart the drone" in p for p in drone["problems"]), drone


def test_a_radio_bridge_frozen_for_a_second_gets_its_link_back_and_lands_the_drone(tmp_path: Path) -> None:
    """The radio bridge frozen for 1 s (link and all: a stalled machine, or interference): past 0.5 s without
    setpoints the firmware's watchdog levels the drone out (measured: it held its height). The bridge calls the
    link lost after 1 s of silence; heard again, it lands the drone before the firmware's 2 s cut-off, instead of
    giving it up."""
    with SitlStack(LINE, tmp_path) as stack:
        hover = hovering(stack)
        stream = stack.stream_setpoints(stack.position())
        time.sleep(STREAMING_S)  # as above
        radio = stack.services["radio"].proc
        t0 = time.monotonic()
        radio.send_signal(signal.SIGSTOP)
        time.sleep(FROZEN_S)
        radio.send_signal(signal.SIGCONT)
        landed = stack.wait_state("landed", 20)
        heights = stack.heights_since(t0)
        reasons = stack.reasons()
        stream.set()
        stack.stop_services()
        after = json.loads(stack.check().stdout)
    soon = [h for t, h in heights if t < FROZEN_S + 0.5]
    print(f"radio bridge frozen {FROZEN_S:.1f} s: lowest {min(soon):.3f} m from a hover at {hover:.3f} m; {reasons}")
    assert landed and any("link back after" in r and "landing" in r for r in reasons), reasons
    assert min(soon) > hover - 0.3, (min(soon), hover)  # levelled out, it did not fall
    assert "locked" not in after["drones"]["cf1"]["supervisor"], after
