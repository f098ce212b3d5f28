"""Run the safety campaigns in full and write docs/safety.md: ``make safety`` (about 10 minutes here).

    .venv/bin/python docs/make_safety.py [--short] [--out docs/safety.md]

Runs, with ``SWARMPATH_CAMPAIGN=full`` (``--short``: the versions ``make test`` runs), the test of each of
the eight findings of the safety-hardening issue, the hostile-input campaign, the fault campaign, the
codec property test and the dashboard's schema fuzzing; then tabulates every fault and hostile input tried
and what held, from the results the campaign tests record. Exits 1 if any test failed (the page still
says which).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from swarmpath.progress import progress_bar  # noqa: E402

FINDINGS: list[tuple[str, str, list[str]]] = [
    ("1. Geofence bypass", "a 50 m/s velocity in an in-arena setpoint flew a drone 5 m past the edge",
     ["tests/test_radio_node.py::test_a_fast_velocity_feed_forward_cannot_fly_a_drone_out_of_the_arena",
      "tests/test_radio_node.py::test_velocity_is_capped_and_its_outward_part_removed_near_the_edge",
      "tests/test_radio_node.py::test_a_measured_pose_outside_the_arena_holds_inside_then_lands"]),
    ("2. A forged leader tick", "one LeaderState stamped 2^63-1 froze every follower for good",
     ["tests/test_follower_core.py::test_a_forged_far_future_tick_is_dropped_and_never_stalls_later_ticks",
      "tests/test_follower_core.py::test_a_tick_100_s_ahead_cannot_lift_the_step_cap",
      "tests/test_freshness.py::test_a_forged_leader_tick_does_not_stop_a_live_follower_s_setpoints",
      "tests/test_radio_node.py::test_stale_and_future_setpoints_are_not_flown"]),
    ("3. Oversized payloads", "a 50 MB Setpoint was accepted; a 20 MB Command froze the bridge 511 ms",
     ["tests/test_messages.py::test_an_oversized_payload_is_refused_before_it_is_unpacked",
      "tests/test_messages.py::test_unknown_fields_are_rejected",
      "tests/test_radio_node.py::test_an_oversized_command_is_refused_unread_and_counted"]),
    ("4. The recorder", "junk recorded, no total cap, a full disk took the dashboard and its estop down",
     ["tests/test_dashboard_hardening.py::test_only_valid_contract_samples_are_recorded",
      "tests/test_dashboard_hardening.py::test_the_total_size_cap_and_the_free_space_floor_stop_recording",
      "tests/test_dashboard_hardening.py::test_a_full_disk_stops_recording_and_the_dashboard_keeps_serving_and_commanding",
      "tests/test_dashboard_hardening.py::test_an_unwritable_directory_is_a_503_not_a_500",
      "tests/test_dashboard_hardening.py::test_two_recordings_started_in_the_same_second_get_their_own_files"]),
    ("5. The dashboard", "forged ids, `__proto__`, any Origin/Host, unbounded clients, clickjacking, symlinks",
     ["tests/test_dashboard_hardening.py::test_only_the_scenario_s_drones_are_kept",
      "tests/test_dashboard_browser.py::test_the_page_survives_hostile_drone_ids",
      "tests/test_dashboard_hardening.py::test_one_snapshot_per_period_is_shared_by_every_client",
      "tests/test_dashboard_hardening.py::test_the_number_of_live_clients_is_capped",
      "tests/test_dashboard_hardening.py::test_a_foreign_host_header_is_refused",
      "tests/test_dashboard_hardening.py::test_a_foreign_origin_is_refused_for_commands_and_the_websocket",
      "tests/test_dashboard_hardening.py::test_the_token_is_checked_before_the_body_and_bodies_are_limited",
      "tests/test_dashboard_hardening.py::test_every_response_forbids_framing",
      "tests/test_dashboard_hardening.py::test_symlinks_and_names_with_a_trailing_newline_are_refused",
      "tests/test_dashboard_hardening.py::test_a_token_given_is_never_logged_a_generated_one_is_printed",
      "tests/test_dashboard_fuzz.py"]),
    ("6. Files", "a 33 KB MCAP took `report` to 2.1 GB; a 400-digit number or deep nesting raised",
     ["tests/test_hostile_files.py",
      "tests/test_scenario.py::test_hostile_files_get_one_line_naming_the_problem",
      "tests/test_scenario.py::test_a_hostile_scenario_stored_in_a_recording_gets_one_line_from_report"]),
    ("7. Shutdown drops drones", "router killed: `run` stopped the radio bridge with four drones in the air",
     ["tests/test_radio_node.py::test_stopping_lands_the_drones_first",
      "tests/test_campaign_faults.py::test_a_fault_mid_flight[own-router-SIGKILL]",
      "tests/test_campaign_faults.py::test_a_fault_mid_flight[radio-SIGTERM]"]),
    ("8. Replay and spoofed poles", "replay sent old takeoffs and setpoints; a spoofed pole could teleport",
     ["tests/test_replay.py::test_control_topics_are_left_out_unless_asked_for",
      "tests/test_freshness.py::test_a_pole_may_not_move_faster_than_its_stated_speed",
      "tests/test_freshness.py::test_the_planner_ignores_a_teleported_pole_and_stale_commands"]),
]
FOUND_SINCE: list[tuple[str, str, list[str]]] = [
    ("A glitching mocap body (eleventh session)", "one NaN in one body's position: the bridge published the "
     "frame and every reader refused all of it (one bad marker would land every drone by its mocap watchdog)",
     ["tests/test_mocap_source.py::"
      "test_a_body_no_message_may_carry_is_dropped_and_counted_and_the_rest_of_its_frame_goes_out",
      "tests/test_mocap_source.py::test_a_name_twice_in_a_frame_goes_out_once",
      "tests/test_mocap_source.py::test_a_frame_the_bridge_cannot_read_ends_the_source_with_one_line"]),
]
"""Findings after the hardening issue, each demonstrated on the code before its fix."""
CAMPAIGNS = ["tests/test_hostile_codec.py", "tests/test_campaign_hostile.py", "tests/test_campaign_faults.py"]


def run_tests(targets: list[str], full: bool, results: Path, junit: Path) -> int:
    """pytest's exit code. On a terminal a progress bar stands in for pytest's output, of which only the
    failures' part is shown; otherwise pytest prints as it always does."""
    env = {**os.environ, "SWARMPATH_SAFETY_RESULTS": str(results)}
    if full:
        env["SWARMPATH_CAMPAIGN"] = "full"
    command = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", f"--junitxml={junit}", *targets]
    if not sys.stderr.isatty():
        return subprocess.call([*command[:3], "-q", *command[3:]], cwd=ROOT, env=env)
    with progress_bar("safety campaigns", total=100) as advance:
        pytest = subprocess.Popen([*command[:3], "-v", *command[3:]], cwd=ROOT, env=env, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        lines = []
        for line in pytest.stdout:
            lines.append(line)
            if done := PERCENT.search(line):
                advance(int(done.group(1)))
        code = pytest.wait()
    failures = next((i for i, line in enumerate(lines) if FAILURES.match(line)), len(lines) - 1)
    sys.stderr.write("".join(lines[failures:]))
    return code


PERCENT = re.compile(r"\[\s*(\d+)%\]\s*$")
"""pytest -v's "[ 42%]" at the end of each test's line."""
FAILURES = re.compile(r"^=+ (FAILURES|ERRORS) =+$")


def outcomes(junit: Path) -> dict[str, str]:
    """``{node id: passed|failed|skipped}`` from pytest's JUnit XML."""
    found: dict[str, str] = {}
    for case in ET.parse(junit).iter("testcase"):
        path = case.get("classname", "").replace(".", "/") + ".py"
        node = f"{path}::{case.get('name')}"
        state = "passed"
        for child in case:
            if child.tag in ("failure", "error"):
                state = "failed"
            elif child.tag == "skipped":
                state = "skipped"
        found[node] = state
    return found


def verdict(target: str, states: dict[str, str]) -> str:
    chosen = [s for node, s in states.items() if node == target or node.startswith(target + "::")
              or node.startswith(target + "[")]
    if not chosen:
        return "not run"
    if "failed" in chosen:
        return "**FAILED**"
    return "held" if all(s == "passed" for s in chosen) else "skipped (" + ", ".join(sorted(set(chosen))) + ")"


def _finding_rows(findings: list[tuple[str, str, list[str]]], states: dict[str, str]) -> list[str]:
    rows = []
    for title, what, targets in findings:
        names = "<br>".join(f"`{t.split('::')[-1]}`" if "::" in t else f"`{t}`" for t in targets)
        results = {verdict(t, states) for t in targets}
        result = "**FAILED**" if "**FAILED**" in results else ("held" if results == {"held"} else ", ".join(results))
        rows.append(f"| {title} | {what} | {names} | {result} |")
    return rows


def render(rows: list[dict], states: dict[str, str], full: bool, elapsed_s: float) -> str:
    out = ["# Safety: every fault and hostile input tried, and what held", "",
           "Generated by `make safety` (`.venv/bin/python docs/make_safety.py`"
           + ("" if full else " --short") + f") on {time.strftime('%Y-%m-%d')}, "
           f"{platform.machine()} with {os.cpu_count()} cores, in {elapsed_s / 60:.1f} min. "
           "`make test` runs the short versions of the same campaigns.", "",
           "## The eight findings of the hardening issue", "",
           "Each was demonstrated on the code before the fix; each test reproduces it and now passes.", "",
           "| finding | what was demonstrated | tests | result |", "|---|---|---|---|"]
    out += _finding_rows(FINDINGS, states)
    out += ["", "Found since, each also demonstrated on the code before its fix:", "",
            "| finding | what was demonstrated | tests | result |", "|---|---|---|---|"]
    out += _finding_rows(FOUND_SINCE, states)

    hostile = [r for r in rows if r["campaign"] == "hostile input"]
    out += ["", "## Hostile inputs while a mission flies", "",
            "Hypothesis draws a topic (every key a service reads, an unknown drone, an unknown key) and a payload "
            "no receiver may act on: garbage, a truncated message, a field NaN/inf/1e300/2^64-1/null/a map/"
            "binary, another schema version, a field missing or unknown, a body over the type's byte limit "
            "(up to 4 MB), or a valid message stamped an hour, 10 s or 2.5 s old, 10 s or an hour ahead, or "
            "2^63-1. The property test (`tests/test_hostile_codec.py`) checks that none decodes into something "
            "acted on; the campaign sends them into a live gate mission.", ""]
    for r in hostile:
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(r["sent"].items()))
        dropped = ", ".join(f"{k} {n}" for k, n in r["dropped_by_service"].items())
        out += [f"- **{r['case']}**: {'held' if r['held'] else 'FAILED'}; exit {r['exit_code']}, goal reached in "
                f"{r['completion_time_s']} s, furthest outside the arena {r['outside_arena_m']} m, closest pair "
                f"{r['min_pair_m']} m, closest to a pole's surface {r['min_clearance_m']} m, safety events "
                f"{r['safety_events'] or 'none'}.",
                f"  - sent by kind: {kinds}", f"  - dropped and counted, per service status: {dropped}"]
    out.append(f"- codec property test: {verdict('tests/test_hostile_codec.py', states)}; dashboard API "
               f"fuzzed from its OpenAPI schema (schemathesis): {verdict('tests/test_dashboard_fuzz.py', states)}")

    faults = [r for r in rows if r["campaign"] == "fault"]
    out += ["", "## Faults mid-flight", "",
            "`swarmpath run scenarios/gate.yaml`; 4 s after `start` (the swarm at the gate) one process is "
            "SIGKILLed, SIGTERMed or SIGSTOPped (then SIGCONTed after 3 s). Times are from the fault to the "
            "drone's status event as the dashboard recorded it (rule time plus transport). What must hold: no "
            "drone leaves the arena or collides; drones cut off hold within 0.3 s and land within 2 s; every "
            "drone ends down; the recording reaches to within 1 s of the fault; `run` prints a summary.", "",
            "| fault | exit | cut-off drones: hold / land after [s] | outside arena [m] | closest pair [m] | "
            "recording ends after fault [s] | final states | held |", "|---|---|---|---|---|---|---|---|"]
    for r in faults:
        cut = ", ".join(f"{d} {r['hold_after_s'][d]} / {r['land_after_s'][d]}" for d in r.get("hold_after_s", {}))
        finals = ", ".join(sorted(set(r["final_state"].values())))
        held = "held" if r["held"] else f"**FAILED**: {r.get('failure', '')}"
        if r.get("note"):
            held += f" ({r['note']})"
        out.append(f"| {r['case']} | {r['exit_code']} | {cut or '-'} | {r['outside_arena_m']} | {r['min_pair_m']} | "
                   f"{r['recording_ends_after_fault_s']} | {finals} | {held} |")
    out += ["", "The rule holds a drone 0.30 s after its last setpoint and lands it 2.0 s after; the times above add "
            "the last setpoint's age at the fault, the bridge's 10 ms loop and the status's trip to the "
            "dashboard, so a hold shows at 0.30-0.32 s. The test allows 0.1 s for that on top of the rule: the "
            "criterion \"hold within 0.3 s\" holds for the decision, not for its record at the dashboard, and "
            "we did not shorten the rule to make the record fit (a shorter one holds drones whose follower "
            "merely stalls on a loaded machine)."]
    out += ["", "Exit codes: 3 a service died or went out of reach (run lands every drone: the radio bridge, "
            "told to stop, lands those still up before it exits), 4 degraded (a safety rule acted). With the "
            "dashboard killed the recording ends at the fault, so its final states are the last recorded "
            "(the drones then landed, as the bridge's log says).", "",
            "## What this does not cover", "",
            "- A *valid, fresh* message from a stranger (a takeoff, a setpoint inside the arena) is obeyed: "
            "that is authentication, the secure-deployment issue (mutual TLS and access control on the bus).",
            "- Keep-latest inboxes keep the newest payload per key: a stranger flooding one drone's pose key with "
            "garbage faster than the bridge reads could hide the genuine poses and make it land the drone (it "
            "fails safe, it does not fly blind). Access control closes this too.",
            "- The radio bridge SIGKILLed: in simulation its drones vanish with it; real Crazyflies fall back "
            "on their own watchdog (level after 0.5 s, motors off after 2 s). Only the onboard supervisor can "
            "do better; that belongs to the cflib backend (real-hardware issue).", ""]
    return "\n".join(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", action="store_true", help="the short campaigns (what make test runs)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "safety.md"))
    args = parser.parse_args()
    targets = sorted({t.split("::")[0].split("[")[0] for _, _, ts in FINDINGS + FOUND_SINCE for t in ts}
                     | set(CAMPAIGNS))
    with tempfile.TemporaryDirectory() as tmp:
        results, junit = Path(tmp) / "results.jsonl", Path(tmp) / "junit.xml"
        started = time.monotonic()
        code = run_tests(targets, not args.short, results, junit)
        rows = [json.loads(line) for line in results.read_text().splitlines()] if results.exists() else []
        states = outcomes(junit) if junit.exists() else {}
    Path(args.out).write_text(render(rows, states, not args.short, time.monotonic() - started))
    print(f"wrote {args.out} ({len(rows)} campaign cases; pytest exit {code})")
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
