"""The hostile-input campaign: Hypothesis payloads on every topic while a mission flies.

No service may crash, every service counts what it drops (its status queryable), no drone may leave the
arena or collide, and the mission completes. Short in ``make test``; ``SWARMPATH_CAMPAIGN=full`` (what
``make safety`` runs) sends many more.
"""

from __future__ import annotations

import collections
import threading
import time

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings

from shared.scenario import load_scenario
from shared.zenoh_config import zenoh_config
from tests.conftest import SCENARIOS
from tests.support.campaign import ARENA_MARGIN_M, FULL, Flight, collided, flight_facts, record_result
from tests.support.hostile import hostile_message
from tests.support.zenoh_helpers import query_status

SCENARIO = SCENARIOS / "gate.yaml"
EXAMPLES = 1500 if FULL else 200
PAUSE_S = 0.008 if FULL else 0.03  # spread over the flight (about 15 s from start to goal)
SENT: collections.Counter[str] = collections.Counter()


SERVICES = ("planner/main", "radio/main", "mocap/main", "follower/cf1", "follower/cf2", "follower/cf3",
            "follower/cf4", "dashboard/main")
COUNTED: dict[str, int] = {}
"""Per service, its latest bad + stale + dropped count, polled while the mission flies."""
POLLED = threading.Condition()
CYCLES = [0]
"""Polls of every service completed so far."""


def _poll_counters(session: zenoh.Session, stop: threading.Event) -> None:
    while not stop.wait(0.5):
        for name in SERVICES:
            try:
                status = query_status(session, f"swarm/svc/{name}/status", timeout=1.0)
            except AssertionError:  # gone (the mission ended) or busy: keep the last count
                continue
            COUNTED[name] = status.bad_inputs + status.stale_inputs + status.dropped_inputs
        with POLLED:
            CYCLES[0] += 1
            POLLED.notify_all()


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("hostile")
    flight = Flight(SCENARIO, tmp / "hostile.mcap").start()
    stop = threading.Event()
    try:
        flight.wait_for("sent start")
        with zenoh.open(zenoh_config(connect=[flight.endpoint], mode="client")) as session:
            poller = threading.Thread(target=_poll_counters, args=(session, stop), daemon=True)
            poller.start()
            yield flight, session
            stop.set()
            poller.join(timeout=10)
    finally:
        stop.set()
        flight.stop()


@settings(max_examples=EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(example=hostile_message(obstacle_names=tuple(o.name for o in load_scenario(SCENARIO).obstacles)))
def test_hostile_payloads_on_every_topic_while_the_mission_flies(flight, example) -> None:
    (run, session), (key, kind, recipe) = flight, example
    if "goal reached" in run.log():
        return  # the barrage is for a flying mission: what is sent after it proves less
    session.put(key, recipe(time.time_ns()))
    SENT[kind] += 1
    time.sleep(PAUSE_S)
    assert run.proc.poll() is None or "goal reached" in run.log(), f"run ended early:\n{run.log()[-3000:]}"


def test_every_service_counted_what_it_dropped(flight) -> None:
    with POLLED:  # one more full poll of every status queryable after the last payload
        target = CYCLES[0] + 2
        assert POLLED.wait_for(lambda: CYCLES[0] >= target, timeout=30)
    dropped = {name: COUNTED.get(name, 0) for name in SERVICES}
    assert all(count > 0 for count in dropped.values()), dropped


def test_the_mission_completed_inside_the_arena_without_collision(flight) -> None:
    run, _ = flight
    code, summary = run.finish()
    assert "exited unexpectedly" not in run.log(), run.log()[-3000:]
    assert code in (0, 4), f"exit {code}:\n{run.log()[-3000:]}"  # 4: a safety rule acted (a stalled follower)
    assert summary is not None and summary["reached_goal"] and summary["collisions"] == 0, summary
    facts = flight_facts(run.record, load_scenario(SCENARIO))
    assert facts.outside_m <= ARENA_MARGIN_M and not collided(facts)
    landed_early = {d: [r for _, r in e if "landing" in r] for d, e in facts.events.items()}
    assert not any(landed_early.values()), landed_early
    record_result({"campaign": "hostile input", "case": f"{sum(SENT.values())} hostile payloads on every topic "
                   "during a gate flight", "sent": dict(SENT),
                   "dropped_by_service": {name: COUNTED.get(name, 0) for name in SERVICES},
                   "held": bool(summary["reached_goal"]), "exit_code": code,
                   "completion_time_s": summary["completion_time_s"], "outside_arena_m": round(facts.outside_m, 3),
                   "min_pair_m": round(facts.min_pair_m, 3), "min_clearance_m": round(facts.min_clearance_m, 3),
                   "safety_events": {d: [r for _, r in e] for d, e in facts.events.items() if e}})
