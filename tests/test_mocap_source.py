"""The motion-capture port: libmotioncapture's real ``mock`` system, a scripted source for moving and
vanishing bodies, and an unreachable VICON that must end in one line within 10 s."""

from __future__ import annotations

import collections
import itertools
import logging
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest

from services.mocap_bridge.motioncapture_source import MotionCaptureSource
from services.mocap_bridge.node import MocapNode
from services.mocap_bridge.source import Body, Frame, SourceError
from shared import messages as m
from swarmpath.live.processes import ProcessGroup, free_port
from tests.conftest import ROOT, SCENARIOS, gate_scenario
from tests.support.fake_context import fake_context
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until

MOCK_BODIES = "cf1(-3.6,1.5,0.0,1,0,0,0);gate_left(-0.12,0.65,0.0,0.7071068,0,0,0.7071068);stray(9,9,9,1,0,0,0)"


def test_the_real_mock_system_gives_frames_of_its_bodies_stamped_on_arrival() -> None:
    source = MotionCaptureSource("mock", "", {"rigid_bodies": MOCK_BODIES, "frequency": "100"})
    try:
        frames: list[Frame] = []
        deadline = time.monotonic() + 5
        while len(frames) < 5 and time.monotonic() < deadline:
            frames += source.frames(time.time_ns())
            time.sleep(0.02)
    finally:
        source.close()
    assert len(frames) >= 5
    bodies = {b.name: b for b in frames[-1].bodies}
    assert bodies["cf1"].position == pytest.approx((-3.6, 1.5, 0.0))
    assert bodies["gate_left"].orientation == pytest.approx((0.0, 0.0, 0.7071068, 0.7071068))  # x, y, z, w
    assert abs(frames[-1].stamp_ns - time.time_ns()) < 1e9
    assert all(a.stamp_ns <= b.stamp_ns for a, b in itertools.pairwise(frames))


def test_a_bad_system_type_or_config_is_one_clear_error() -> None:
    with pytest.raises(SourceError, match="unknown motion-capture type"):
        MotionCaptureSource("kinect", "")
    with pytest.raises(SourceError, match="cannot connect to qualisys"):
        MotionCaptureSource("qualisys", "127.0.0.1", connect_timeout_s=8)


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` now (from /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _state(pid: int) -> str | None:
    """A process's state letter (``Z``: a zombie), or None once it is gone from the process table."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def test_an_unreachable_vicon_ends_the_bridge_with_one_line_within_10_s_and_leaves_no_process(router: str) -> None:
    started = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "services.mocap_bridge", "--scenario", str(SCENARIOS / "gate.yaml"),
                             "--connect", router, "--source", "motioncapture", "--type", "vicon", "--hostname",
                             f"127.0.0.1:{free_port()}"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    children: set[int] = set()
    while proc.poll() is None and time.monotonic() - started < 30:
        children |= _children(proc.pid)  # the driver's child (and any helper) while the bridge waits for it
        time.sleep(0.05)
    _, stderr = proc.communicate(timeout=30)
    elapsed = time.monotonic() - started
    assert proc.returncode != 0 and elapsed < 10.0, (proc.returncode, elapsed)
    problem = [line for line in stderr.splitlines() if "vicon" in line]
    assert problem and "Traceback" not in stderr, stderr
    assert children, "the driver runs in a child process"
    left = {pid: _state(pid) for pid in children if _state(pid) is not None}
    assert not left, f"left behind (Z: a zombie): {left}"


class ScriptedSource:
    """A pose source at the same interface, playing a script of frames: bodies that move and vanish."""

    needs_truth = False
    name = "scripted"

    def __init__(self, script: list[tuple[float, list[Body]]], start_ns: int) -> None:
        self.script = [(start_ns + int(t * 1e9), bodies) for t, bodies in script]

    def capture(self, *_: object) -> None:
        pass

    def frames(self, now_ns: int) -> list[Frame]:
        due = [Frame.of_bodies(t, b) for t, b in self.script if t <= now_ns]
        self.script = [(t, b) for t, b in self.script if t > now_ns]
        return due

    def wait_s(self, now_ns: int) -> float:
        return 0.01

    def close(self) -> None:
        pass


def test_moving_poles_are_published_and_a_vanished_body_is_reported_not_held(caplog) -> None:
    scenario = gate_scenario()
    ctx, bus = fake_context("mocap", scenario)
    t0 = time.time_ns()
    script = [(k * 0.01, [Body("cf1", (-3.6 + 0.001 * k, 1.5, 0.0)), Body("gate_left", (-0.12 + 0.001 * k, 0.65, 0.0)),
                          *([Body("cf2", (-3.0, 2.1, 0.0))] if k < 10 else []), Body("unknown", (0.0, 0.0, 0.0))])
              for k in range(40)]
    node = MocapNode(ctx, ["cf1", "cf2"], ScriptedSource(script, t0), per_drone_poses=True)
    with caplog.at_level(logging.WARNING):
        for k in range(41):
            node.step(t0 + int(k * 0.01e9))
    cf2 = bus.messages("swarm/drone/cf2/pose", m.Pose)
    assert len(cf2) == 10, "nothing is published for a body once it vanished"
    frames = bus.messages("swarm/mocap/main/frame", m.MocapFrame)
    assert len(frames) == 40 and [f.ids for f in frames[9:11]] == [("cf1", "cf2"), ("cf1",)]  # cf2 gone at k=10
    assert dict(frames[9].poses())["cf2"] == cf2[-1] and "gate_left" not in frames[0].ids  # poles apart
    pole = bus.messages("swarm/obstacle/gate_left/pose", m.ObstaclePose)
    assert len(pole) == 40 and pole[-1].position[0] == pytest.approx(-0.12 + 0.039)
    assert pole[-1].radius == scenario.obstacles[0].radius
    assert any("body cf2 vanished" in r.message for r in caplog.records)
    assert "swarm/drone/unknown/pose" not in bus.published
    statuses = bus.messages("swarm/mocap/main/status", m.MocapStatus)
    assert len(statuses) == 1 and statuses[0].source == "scripted"  # the first at once, the next 0.5 s later
    states, rates, ages = node.tracker.body_states(t0 + int(0.4e9))
    by_body = dict(zip(node.tracker.expected, zip(states, rates, ages, strict=True), strict=True))
    assert by_body["cf1"] == ("tracked", 40.0, 0.01)  # 40 frames over the last second, the last 10 ms ago
    assert by_body["cf2"] == ("vanished", 10.0, 0.31)
    assert by_body["gate_left"][0] == "tracked" and by_body["gate_right"] == ("unseen", 0.0, -1.0)


def test_the_bridge_streams_the_mock_system_onto_the_bus(router: str) -> None:
    procs = ProcessGroup()
    procs.start("mocap", [sys.executable, "-m", "services.mocap_bridge", "--connect", router, "--scenario",
                          str(SCENARIOS / "gate.yaml"), "--source", "motioncapture", "--type", "mock",
                          "--mocap-option", f"rigid_bodies={MOCK_BODIES}", "--mocap-option", "frequency=100"])
    got: dict[str, list] = {"pose": [], "pole": []}
    arrived = threading.Event()
    try:
        with open_session(router) as session:
            assert Liveliness(session).wait("swarm/alive/mocap/main")
            subs = [session.declare_subscriber("swarm/mocap/main/frame", lambda s: (got["pose"].append(
                        dict(m.decode(m.MocapFrame, s.payload.to_bytes()).poses())["cf1"]), arrived.set())),
                    session.declare_subscriber("swarm/obstacle/gate_left/pose", lambda s: got["pole"].append(
                        m.decode(m.ObstaclePose, s.payload.to_bytes())))]
            assert wait_until(lambda: len(got["pose"]) >= 20 and len(got["pole"]) >= 20, 10, arrived)
            for sub in subs:
                sub.undeclare()
    finally:
        codes = procs.stop()
    assert codes["mocap"] == 0
    assert got["pose"][-1].position == pytest.approx((-3.6, 1.5, 0.0))
    assert abs(got["pose"][-1].stamp_ns - time.time_ns()) < 2e9


def test_a_body_no_message_may_carry_is_dropped_and_counted_and_the_rest_of_its_frame_goes_out(caplog) -> None:
    """A system's glitch (a NaN, a position 5 km off, a quaternion component above 1) must not make every
    reader refuse the whole frame: that body is left out (a bad input), the others are published."""
    scenario = gate_scenario()
    ctx, bus = fake_context("mocap", scenario)
    t0 = time.time_ns()
    nan = float("nan")
    glitches = [[Body("cf2", (nan, 2.1, 0.0))], [Body("cf2", (5000.0, 2.1, 0.0))],
                [Body("cf2", (-3.0, 2.1, 0.0), (0.0, 0.0, 1.5, 0.5))],
                [Body("cf2", (-3.0, 2.1, 0.0)), Body("gate_left", (float("inf"), 0.65, 0.0))]]
    script = [(k * 0.01, [Body("cf1", (-3.6, 1.5, 0.0)), *glitch, Body("stray", (nan, nan, nan))])
              for k, glitch in enumerate(glitches)]
    node = MocapNode(ctx, ["cf1", "cf2"], ScriptedSource(script, t0))
    with caplog.at_level(logging.WARNING):
        for k in range(len(glitches)):
            node.step(t0 + int(k * 0.01e9))
    frames = bus.messages("swarm/mocap/main/frame", m.MocapFrame)  # each decodes: a reader accepts them
    assert [f.ids for f in frames] == [("cf1",), ("cf1",), ("cf1",), ("cf1", "cf2")]
    assert frames[3].positions.tolist() == [[-3.6, 1.5, 0.0], [-3.0, 2.1, 0.0]]
    assert "swarm/obstacle/gate_left/pose" not in bus.published
    assert ctx.counters.bad_inputs == 4, "the stray body is not ours to count"
    assert any("dropped bodies" in r.message and "cf2" in r.message for r in caplog.records)
    states, _, _ = node.tracker.body_states(t0 + int(0.04e9))
    assert dict(zip(node.tracker.expected, states, strict=True))["cf2"] == "tracked"  # seen whole in the last frame


def test_a_name_twice_in_a_frame_goes_out_once() -> None:
    scenario = gate_scenario()
    ctx, bus = fake_context("mocap", scenario)
    t0 = time.time_ns()
    script = [(0.0, [Body("cf1", (-3.6, 1.5, 0.0)), Body("cf1", (9.0, 9.0, 0.0)), Body("cf2", (-3.0, 2.1, 0.0))])]
    MocapNode(ctx, ["cf1", "cf2"], ScriptedSource(script, t0)).step(t0)
    (frame,) = bus.messages("swarm/mocap/main/frame", m.MocapFrame)
    assert frame.ids == ("cf1", "cf2") and frame.positions[0].tolist() == [-3.6, 1.5, 0.0]


def test_a_frame_from_rows_of_different_lengths_is_refused() -> None:
    with pytest.raises(ValueError, match="2 names, 1 positions"):
        Frame.of(0, ["cf1", "cf2"], [(0.0, 0.0, 0.0)])
    frame = Frame.of(0, ["cf1"], [(1.0, 2.0, 3.0)])
    assert frame.bodies == (Body("cf1", (1.0, 2.0, 3.0)),) and not frame.positions.flags.writeable


def test_a_frame_the_bridge_cannot_read_ends_the_source_with_one_line() -> None:
    """The driver's child process sends names and rows; rows that do not match their names (a broken driver)
    stop the source with an error the node reports, not a reader thread dying in silence."""
    source = MotionCaptureSource.__new__(MotionCaptureSource)  # the reader alone, without a driver process
    source.kind, source.hostname, source.error, source.received = "mock", "", None, 0
    source._frames, source._lock = collections.deque(), threading.Lock()
    read_end, write_end = os.pipe()
    with os.fdopen(write_end, "wb") as child:  # what the child writes: msgpack items
        child.write(msgpack.packb(["frame", [["cf1"], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]]))
        child.write(msgpack.packb(["frame", [["cf1", "cf2"], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]]))
    source._out = os.fdopen(read_end, "rb", buffering=0)
    source._items = msgpack.Unpacker(source._out)
    source._read()  # returns at the bad frame
    assert source.received == 1 and "cannot read" in (source.error or "")
    assert len(source.frames(time.time_ns())) == 1  # the good frame still comes out ...
    with pytest.raises(SourceError, match="cannot read"):
        source.frames(time.time_ns())  # ... then the error


@pytest.mark.parametrize(("flag", "said"), [("--noise=5", "mocap noise_m must be in [0, 1], got 5"),
                                            ("--seed=-1", "mocap seed must be in [0, 4294967295], got -1"),
                                            ("--rate=0.5", "mocap rate_hz must be in [1, 1000], got 0.5")])
def test_a_flag_beyond_the_scenario_s_bounds_is_one_line_before_any_session(flag: str, said: str) -> None:
    result = subprocess.run([sys.executable, "-m", "services.mocap_bridge", "--scenario", str(SCENARIOS / "gate.yaml"),
                             flag, "--connect", "tcp/127.0.0.1:9"], cwd=ROOT, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2 and result.stderr == f"swarmpath-mocap: {said} (see swarmpath-mocap -h)\n", \
        result.stderr
