"""The gate flown beside a lab workstation's loads (prints figures): swarmpath/bench/load_campaign.py says what.

    .venv/bin/python benchmarks/bench_load.py [--flights 10] [--loads none,pages,busy,sweep,disk]
                                              [--realtime auto|off] [--docs docs/speed.md]

``make load`` is ``--flights 10 --docs docs/speed.md``: the table replaces the section "Beside a busy
workstation" of that file. Exits 1 if any flight did not hold.
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from swarmpath.bench.load_campaign import LOADS, Flight, fly_beside, table

HEADING = "## Beside a busy workstation"
NEXT_HEADING = "\n## "


def write_section(path: Path, lines: list[str]) -> None:
    """Replace (or append) the section under ``HEADING`` in ``path``."""
    text = path.read_text() if path.exists() else ""
    section = "\n".join([HEADING, "", *lines]) + "\n"
    if HEADING in text:
        head, rest = text.split(HEADING, 1)
        tail = rest[rest.index(NEXT_HEADING) + 1:] if NEXT_HEADING in rest else ""
        text = head + section + ("\n" + tail if tail else "")
    else:
        text = text.rstrip() + "\n\n" + section
    path.write_text(text)


def interrupted(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt  # so that the flight and its load are stopped on the way out


def main() -> int:
    signal.signal(signal.SIGTERM, interrupted)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=10, help="flights per load (default %(default)s)")
    parser.add_argument("--loads", default=",".join(LOADS), help="comma-separated, of: " + ", ".join(LOADS))
    parser.add_argument("--realtime", choices=("auto", "off"), default="auto",
                        help="the services' --realtime (off: as before issue 24)")
    parser.add_argument("--docs", metavar="FILE.md", help="write the table into this file's section")
    args = parser.parse_args()
    loads = args.loads.split(",")
    if unknown := set(loads) - set(LOADS):
        print(f"bench_load: unknown load {', '.join(sorted(unknown))} (known: {', '.join(LOADS)})", file=sys.stderr)
        return 2
    started = time.monotonic()
    flights: list[Flight] = []
    for load in loads:
        for i in range(args.flights):
            flight = fly_beside(load, args.realtime)
            flights.append(flight)
            t = flight.timing
            print(f"{load} #{i + 1}: exit {flight.code}, {flight.safety_events} safety event(s), setpoint p99 "
                  f"{1e3 * t.get('setpoint_latency_p99_s', float('nan')):.1f} ms, pose p99 "
                  f"{1e3 * t.get('pose_latency_p99_s', float('nan')):.1f} ms, gaps "
                  f"{1e3 * t.get('setpoint_gap_max_s', float('nan')):.0f} / "
                  f"{1e3 * t.get('pose_gap_max_s', float('nan')):.0f} ms, {flight.steal:.0%} stolen"
                  + ("" if flight.code == 0 else f" ({flight.last_line})"), flush=True)
    rows = table(flights)
    print("\n".join(rows))
    if args.docs:
        write_section(Path(args.docs), [
            f"`make load` (`.venv/bin/python benchmarks/bench_load.py --flights {args.flights} --docs "
            f"docs/speed.md`, --realtime {args.realtime}), {time.strftime('%Y-%m-%d')}, {platform.node()}: "
            f"{os.cpu_count()} cores, {(time.monotonic() - started) / 60:.0f} min. Each load starts as the "
            "drones are told to take off. A flight holds if it exits 0 with no safety event and its setpoint "
            "latency p99 at the radio bridge (worst 2 s window) is at most 20 ms.", "", *rows])
    return 0 if all(f.held for f in flights) else 1


if __name__ == "__main__":
    sys.exit(main())
