"""The fault campaign: each service in turn SIGKILLed or SIGSTOPped mid-flight (and the router killed).

What must hold: no drone leaves the arena or collides; drones that lose their inputs hold within 0.3 s and
land within 2 s; the others finish or land; the recording stays readable to within 1 s of the fault; ``run``
prints a summary. Short in ``make test``; every case with ``SWARMPATH_CAMPAIGN=full`` (``make safety``).
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass

import pytest

from shared.scenario import load_scenario
from tests.conftest import SCENARIOS
from tests.support.campaign import ARENA_MARGIN_M, FULL, Flight, collided, flight_facts, record_result, service_pid

SCENARIO = SCENARIOS / "gate.yaml"
FAULT_AFTER_START_S = 4.0
"""When the fault strikes: mid-flight, the swarm between the gate posts (the mission takes about 14 s)."""
STOPPED_FOR_S = 3.0
"""How long a SIGSTOPped process stays frozen before SIGCONT."""
HOLD_WITHIN_S, LAND_WITHIN_S = 0.3, 2.0
TRANSPORT_SLACK_S = 0.1
"""A status travels bridge -> router -> dashboard and is stamped at receipt: allowed on top of the rules' times."""
ALL = ("cf1", "cf2", "cf3", "cf4")


@dataclass(frozen=True)
class Fault:
    target: str  # "router", or a service module
    signal: signal.Signals
    argv_has: tuple[str, ...] = ()  # to pick one follower
    loses_inputs: tuple[str, ...] = ()  # drones left without setpoints or poses
    lands_by_command: bool = False  # run aborts and lands every drone itself
    own_router: bool = False  # the router run starts itself (else a router the test runs, which run joins)

    @property
    def case_id(self) -> str:
        """A test id: ``follower-cf2-SIGSTOP``, ``own-router-SIGKILL``."""
        who = self.target.replace("services.", "").replace("_bridge", "")
        if self.target == "router":
            who = "own-router" if self.own_router else "lab-router"
        return "-".join([who, *self.argv_has[-1:], self.signal.name])

    @property
    def name(self) -> str:
        who = self.target.replace("services.", "") + (f" ({self.argv_has[-1]})" if self.argv_has else "")
        if self.target == "router":
            who = "run's own router" if self.own_router else "lab router (run joined it)"
        return f"{who} {self.signal.name}"


CASES = [
    Fault("services.follower", signal.SIGSTOP, ("--drones", "cf2"), loses_inputs=("cf2",)),
    Fault("services.mocap_bridge", signal.SIGKILL, loses_inputs=ALL),
    Fault("router", signal.SIGKILL, lands_by_command=True, own_router=True),
    Fault("router", signal.SIGKILL, lands_by_command=True),
    Fault("services.radio_bridge", signal.SIGTERM),
    Fault("services.dashboard", signal.SIGKILL, lands_by_command=True),
]
FULL_ONLY = [
    Fault("services.follower", signal.SIGKILL, ("--drones", "cf3"), loses_inputs=("cf3",)),
    Fault("services.mocap_bridge", signal.SIGSTOP, loses_inputs=ALL),
    Fault("services.planner", signal.SIGKILL, lands_by_command=True),
    Fault("services.planner", signal.SIGSTOP, loses_inputs=ALL),
    Fault("services.dashboard", signal.SIGSTOP),
    Fault("services.radio_bridge", signal.SIGSTOP),
    Fault("services.radio_bridge", signal.SIGKILL),
    Fault("router", signal.SIGSTOP),
]


def _pid(flight: Flight, fault: Fault) -> int:
    if fault.target == "router":  # run's own router (finding 7), or the one the lab runs and run joined
        return flight.own_router_pid() if fault.own_router else flight.router.children[0].proc.pid
    return service_pid(SCENARIO, fault.target, fault.argv_has)


@pytest.mark.parametrize("fault", CASES + (FULL_ONLY if FULL else []), ids=lambda f: f.case_id)
def test_a_fault_mid_flight(tmp_path, fault: Fault) -> None:
    scenario = load_scenario(SCENARIO)
    flight = Flight(SCENARIO, tmp_path / "fault.mcap", own_router=fault.own_router).start()
    try:
        flight.wait_for("sent start")
        time.sleep(FAULT_AFTER_START_S)  # the fault's moment, chosen: not a readiness wait
        pid = _pid(flight, fault)
        fault_ns = time.time_ns()
        os.kill(pid, fault.signal)
        if fault.signal == signal.SIGSTOP:
            time.sleep(STOPPED_FOR_S)
            os.kill(pid, signal.SIGCONT)
        code, summary = flight.finish()
    finally:
        flight.stop()
    log = flight.log()
    facts = flight_facts(flight.record, scenario)
    after = {d: [((t - fault_ns) / 1e9, r) for t, r in e if t >= fault_ns - int(0.05e9)]
             for d, e in facts.events.items()}
    row = {"campaign": "fault", "case": fault.name, "exit_code": code, "outside_arena_m": round(facts.outside_m, 3),
           "min_pair_m": round(facts.min_pair_m, 3), "min_clearance_m": round(facts.min_clearance_m, 3),
           "recording_ends_after_fault_s": round((facts.last_log_ns - fault_ns) / 1e9, 2),
           "final_state": facts.final_state, "reached_goal": bool(summary and summary["reached_goal"]),
           "events_after_fault": {d: [(round(t, 3), r) for t, r in e] for d, e in after.items() if e}}
    try:
        assert summary is not None, f"run printed no summary (exit {code}):\n{log[-3000:]}"
        assert facts.outside_m <= ARENA_MARGIN_M, f"a drone left the arena by {facts.outside_m:.2f} m"
        assert not collided(facts), (facts.min_pair_m, facts.min_clearance_m)
        assert facts.last_log_ns >= fault_ns - 1e9, "the recording does not reach to within 1 s of the fault"
        assert "exiting with drones still in the air" not in log
        for drone in fault.loses_inputs:
            times = after[drone]
            held = [t for t, r in times if "holding" in r or "landing" in r]
            landed = [t for t, r in times if "landing" in r]
            assert held and held[0] <= HOLD_WITHIN_S + TRANSPORT_SLACK_S, (drone, times)
            assert landed and landed[0] <= LAND_WITHIN_S + TRANSPORT_SLACK_S, (drone, times)
            row.setdefault("hold_after_s", {})[drone] = round(held[0], 3)
            row.setdefault("land_after_s", {})[drone] = round(landed[0], 3)
        if fault.target == "services.radio_bridge" and fault.signal == signal.SIGKILL:
            row["note"] = ("nothing ground-side can hold: the simulated drones die with the bridge (real ones "
                           "fall back on their onboard watchdog)")
        else:
            down = [d for d, s in facts.final_state.items() if s in ("landed", "emergency")]
            last_words = "every drone is down" in log
            assert len(down) == len(scenario.drone_ids) or last_words, (facts.final_state, log[-2000:])
            if len(down) < len(scenario.drone_ids):
                row["note"] = "the recording ends at the fault; the radio bridge logged every drone down"
        row["held"] = True
    except AssertionError as exc:
        row["held"] = False
        row["failure"] = str(exc).splitlines()[0][:300]
        raise
    finally:
        record_result(row)
