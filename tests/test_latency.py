"""Input timeliness (shared/latency.py): latency from stamp to arrival, late and lost messages, as a service
reports them in its status; the radio bridge and the followers measure theirs."""

from __future__ import annotations

import dataclasses

import pytest

from services.radio_bridge.node import RadioNode
from services.radio_bridge.sim_backend import SimBackend, SimDrones
from shared import messages as m
from shared.clock import wall_ns
from shared.latency import LATE_AFTER_S, WINDOW_S, InputMeter
from tests.conftest import gate_scenario
from tests.support.fake_context import fake_context

MS = 1_000_000


def test_the_meter_gives_percentiles_over_its_window_and_counts_late_and_lost() -> None:
    meter = InputMeter(("setpoint",))
    t0 = 10**18
    for seq in range(100):  # 1..100 ms late, one key, no gaps
        meter.observe("setpoint", "k", seq, t0 + seq * 10 * MS, t0 + seq * 10 * MS + (seq + 1) * MS)
    f = meter.figures(t0 + 99 * 10 * MS + 100 * MS)["setpoint"]
    assert f.p50_s == pytest.approx(0.0505, abs=1e-4) and f.max_s == pytest.approx(0.100)
    assert f.late == sum(1 for s in range(100) if (s + 1) * MS > LATE_AFTER_S * 1e9) and f.lost == 0
    meter.observe("setpoint", "k", 105, t0 + 2 * 10**9, t0 + 2 * 10**9 + MS, superseded=2)  # 100..104: 2 replaced
    assert meter.figures(t0 + 2 * 10**9)["setpoint"].lost == 3
    later = meter.figures(t0 + int((WINDOW_S + 3) * 1e9))["setpoint"]
    assert (later.p50_s, later.p99_s, later.max_s) == (0.0, 0.0, 0.0) and later.lost == 3   # the window emptied


def test_the_longest_gap_is_per_key_over_the_window() -> None:
    """Two keys at 100 Hz interleaved: the topic never goes 10 ms without an arrival, but a key that pauses for
    250 ms is a 250 ms gap; once the pause leaves the window, so does the gap."""
    meter = InputMeter(("pose",))
    t0 = 10**18
    arrivals = [(key, t) for t in range(0, 1000, 10) for key in ("a", "b") if not (key == "b" and 400 < t < 650)]
    for seq, (key, t) in enumerate(arrivals):
        meter.observe("pose", key, seq, t0 + t * MS, t0 + t * MS + MS)
    assert meter.figures(t0 + 1000 * MS)["pose"].gap_max_s == pytest.approx(0.250)
    for t in range(1000, 3000, 10):
        meter.observe("pose", "a", 0, t0 + t * MS, t0 + t * MS + MS)
        meter.observe("pose", "b", 0, t0 + t * MS, t0 + t * MS + MS)
    assert meter.figures(t0 + 3000 * MS)["pose"].gap_max_s == pytest.approx(0.010)


def test_a_status_carries_one_figure_per_measured_topic_and_refuses_mismatched_lists() -> None:
    ctx, _ = fake_context("radio", gate_scenario())
    ctx.measure("setpoint", "pose")
    status = ctx.status(0)
    assert status.input_topics == ("setpoint", "pose") and status.lost_inputs == (0, 0)
    assert m.decode(m.ServiceStatus, m.encode(status)) == status
    with pytest.raises(m.DecodeError, match="differ in length"):
        m.decode(m.ServiceStatus, m.encode(dataclasses.replace(status, lost_inputs=(0,))))


def test_the_radio_bridge_reports_setpoint_latency_and_losses_not_what_its_inbox_replaced() -> None:
    sc = gate_scenario()
    ctx, bus = fake_context("radio", sc)
    sim = SimDrones(list(sc.drone_ids), sc.start_slots(), sc.altitude)
    node = RadioNode(ctx, SimBackend(sim))
    key = "swarm/drone/cf1/setpoint"

    def send(seq: int, age_ms: float) -> None:
        bus.put(key, m.encode(m.Setpoint(stamp_ns=wall_ns() - int(age_ms * MS), seq=seq,
                                         position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0), yaw=0.0)))

    t = 0.0
    for seq in (0, 1, 2, 4, 5):          # 3 lost on the way
        send(seq, 3.0)
        t += 0.01
        node.tick(t, wall_ns(), 0.01)
    send(6, 3.0)
    send(7, 30.0)                       # 6 replaced in the inbox before the bridge read it: not lost; 7 late
    node.tick(t + 0.01, wall_ns(), 0.01)
    status = ctx.status(0)
    i = status.input_topics.index("setpoint")
    assert status.lost_inputs[i] == 1 and status.late_inputs[i] == 1
    assert 0.003 <= status.latency_p50_s[i] < 0.02 and 0.030 <= status.latency_max_s[i] < 0.05
