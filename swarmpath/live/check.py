"""``swarmpath check SCENARIO --crazyflies FILE [--mocap TYPE --mocap-host H] [--json]``: a preflight.

Connects to every Crazyflie of the fleet file (without arming or flying) and, if asked, to the motion-
capture system; prints per drone: connected, battery [V], link quality and round trip, supervisor state, its mocap
body seen and at what rate, its distance from its start slot, and what is wrong. Exit 0 only when every drone
is ready; 1 when one is not; 2 for a bad file or flag (one line).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import numpy as np

from services.mocap_bridge.motioncapture_source import TYPES, MotionCaptureSource, parse_options
from services.mocap_bridge.source import SourceError
from services.radio_bridge.cflib_backend import CflibBackend
from services.radio_bridge.core import GROUND_Z_TOLERANCE_M
from services.radio_bridge.crazyflies import MAX_START_OFFSET_M, FleetError, load_fleet
from services.radio_bridge.radio_plan import DonglePlan, format_plans
from shared.clock import wall_ns
from shared.scenario import load_scenario_or_report

LISTEN_S = 2.0
"""How long the check listens to the drones' logs and the mocap system [s]."""
MIN_MOCAP_HZ = 50.0


def add_check_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO.yaml")
    parser.add_argument("--crazyflies", required=True, metavar="FILE.yaml", help="the fleet file")
    parser.add_argument("--mocap", choices=TYPES, help="motion-capture system to check too")
    parser.add_argument("--mocap-host", metavar="HOST", help="its server")
    parser.add_argument("--mocap-option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _mocap_bodies(args: argparse.Namespace) -> tuple[dict[str, tuple[int, tuple[float, ...]]], str | None]:
    """Per body name: frames seen in ``LISTEN_S`` and the last position; or why the system cannot be read."""
    try:
        source = MotionCaptureSource(args.mocap, args.mocap_host or "", parse_options(args.mocap_option))
    except (SourceError, ValueError) as exc:
        return {}, str(exc)
    seen: dict[str, tuple[int, tuple[float, ...]]] = {}
    try:
        deadline = time.monotonic() + LISTEN_S
        while time.monotonic() < deadline:
            for frame in source.frames(wall_ns()):
                for body in frame.bodies:
                    seen[body.name] = (seen.get(body.name, (0, ()))[0] + 1, body.position)
            time.sleep(0.01)
    except SourceError as exc:
        return seen, str(exc)
    finally:
        source.close()
    return seen, None


def _mocap_problems(drone_id: str, entry: dict[str, Any], seen: tuple[int, tuple[float, ...]],
                    slot: np.ndarray) -> list[str]:
    """What the mocap says is wrong with one drone before take-off; its rate and offset go into ``entry``."""
    count, position = seen
    entry["mocap_rate_hz"] = round(count / LISTEN_S, 1)
    if not count:
        return [f"mocap body {drone_id} not seen"]
    problems = []
    off = math.dist(position[:2], slot[:2])
    entry["from_start_slot_m"] = round(off, 3)
    if off > MAX_START_OFFSET_M:
        problems.append(f"{off:.2f} m from its start slot (at most {MAX_START_OFFSET_M} m)")
    if abs(position[2]) > GROUND_Z_TOLERANCE_M:  # what the radio bridge refuses to take off from
        problems.append(f"mocap says z = {position[2]:.2f} m on the ground: is the system Z-up?")
    if count / LISTEN_S < MIN_MOCAP_HZ:
        problems.append(f"mocap rate {count / LISTEN_S:.0f} Hz, below {MIN_MOCAP_HZ:.0f} Hz")
    return problems


def _print_table(result: dict[str, Any]) -> None:
    for drone_id, e in result["drones"].items():
        battery = f"{e['battery_v']:.2f} V" if e["battery_v"] is not None else "-"
        print(f"{drone_id:<8}{'connected' if e['connected'] else 'NOT CONNECTED':<15}{battery:<9}"
              f"link {e['link_quality']:.0%} {e['link_latency_s'] * 1000:4.0f} ms  "
              + ("ok" if not e["problems"] else "; ".join(e["problems"])))
    for radio in result["radios"]:
        print(radio["line"])
    print("ready" if result["ready"] else "NOT READY")


def _radio_entry(plan: DonglePlan) -> dict[str, Any]:
    """A Crazyradio's budget: its drones, their rates [Hz], what it carries [packets/s], how busy [0..1]."""
    return {"dongle": plan.dongle, "channel": plan.channel, "drones": list(plan.drones),
            "setpoint_hz": plan.setpoint_hz, "pose_hz": plan.pose_hz, "packets_per_s": round(plan.packets_per_s),
            "busy": round(plan.busy, 3), "fits": plan.fits, "line": format_plans([plan])}


def check(args: argparse.Namespace) -> int:
    scenario = load_scenario_or_report(args.scenario, "swarmpath check")
    if scenario is None:
        return 2
    try:
        fleet = load_fleet(args.crazyflies, scenario)
    except FleetError as exc:
        print(f"swarmpath check: {exc}", file=sys.stderr)
        return 2
    if fleet.unused:
        print(f"swarmpath check: {args.crazyflies}: {fleet.unused_line()}", file=sys.stderr)
    try:
        backend = CflibBackend(fleet, scenario.altitude, require_all=False)
    except ValueError as exc:  # no Crazyradio at all
        print(f"swarmpath check: {exc}", file=sys.stderr)
        return 1
    try:
        bodies, mocap_problem = _mocap_bodies(args) if args.mocap else ({}, None)
        if not args.mocap:
            time.sleep(LISTEN_S)  # let the log blocks bring battery and supervisor state
        drones = backend.preflight()
    finally:
        backend.close()
    slots = dict(zip(scenario.drone_ids, scenario.start_slots(), strict=True))
    result: dict[str, Any] = {"ready": True, "drones": {}, "mocap": args.mocap, "mocap_problem": mocap_problem,
                              "radios": [_radio_entry(p) for p in backend.plans]}
    for plan in backend.plans:
        if not plan.fits:
            result["ready"] = False
    for d in drones:
        entry: dict[str, Any] = {"connected": d.connected, "uri": d.uri, "battery_v": d.battery_v,
                                 "link_quality": d.link_quality, "link_latency_s": d.link_latency_s,
                                 "supervisor": list(d.supervisor)}
        problems = list(d.problems)
        if args.mocap:
            problems += _mocap_problems(d.drone_id, entry, bodies.get(d.drone_id, (0, ())), slots[d.drone_id])
        if mocap_problem:
            problems.append(f"mocap: {mocap_problem}")
        entry["problems"] = problems
        result["drones"][d.drone_id] = entry
        result["ready"] = result["ready"] and not problems
    if args.json:
        print(json.dumps(result))
    else:
        _print_table(result)
    return 0 if result["ready"] else 1
