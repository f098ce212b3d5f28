"""``swarmpath cmd`` (send a mission command) and ``swarmpath status`` (query every service)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import threading

import zenoh

from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import MAX_SKEW_S
from shared.keys import Keys, check_name
from shared.units import NS_PER_S
from shared.zenoh_config import ZenohConfigError, add_zenoh_args, config_from_args, open_session

STATUS_TIMEOUT_S = 2.0
CLOCK_WARN_S = 0.05
"""A service whose clock is this far [s] from ours is worth a warning (poses live 0.25 s)."""
DISCOVERY_TIMEOUT_S = 3.0


def wait_matching(entity: zenoh.Publisher | zenoh.Querier, timeout_s: float = DISCOVERY_TIMEOUT_S) -> bool:
    """Wait until Zenoh knows a subscriber (or queryable) matching ``entity``; False on time-out."""
    matched = threading.Event()
    listener = entity.declare_matching_listener(lambda status: matched.set() if status.matching else None)
    try:
        return entity.matching_status.matching or matched.wait(timeout_s)
    finally:
        listener.undeclare()


def add_cmd_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("command", choices=m.COMMANDS)
    parser.add_argument("--drones", metavar="ID[,ID...]", default="", help="only these drones (default: all)")
    add_zenoh_args(parser)


def add_status_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--require", action="append", default=[], metavar="SERVICE[/INSTANCE]",
                        help="exit 1 unless this service answered and is ready (repeatable; a container's "
                             "healthcheck)")
    add_zenoh_args(parser)


def _open(args: argparse.Namespace) -> zenoh.Session | None:
    try:
        Keys(args.namespace)
        conf = config_from_args(args)
    except (ZenohConfigError, ValueError) as exc:
        print(f"swarmpath: {exc}", file=sys.stderr)
        return None
    return open_session(conf, "swarmpath")


def send_command(args: argparse.Namespace) -> int:
    drones = tuple(d.strip() for d in args.drones.split(",") if d.strip())
    try:
        for d in drones:
            check_name("drone id", d)
    except ValueError as exc:
        print(f"swarmpath cmd: {exc}", file=sys.stderr)
        return 2
    session = _open(args)
    if session is None:
        return 2
    with session:
        publisher = session.declare_publisher(Keys(args.namespace).cmd)
        if not wait_matching(publisher):
            print(f"swarmpath cmd: no service listens on {Keys(args.namespace).cmd}; nothing sent", file=sys.stderr)
            return 1
        msg = m.Command(stamp_ns=wall_ns(), seq=0, command=args.command, drones=drones)
        publisher.put(m.encode(msg))
        publisher.undeclare()
    print(f"sent {args.command} to {', '.join(drones) or 'all drones'}")
    return 0


def _timeliness(status: m.ServiceStatus) -> str:
    """Per measured input: latency p99 / max over the last 2 s [ms], late and lost since the start."""
    parts = [f"{topic} p99 {p99 * 1000:.1f}/max {top * 1000:.1f} ms late {late} lost {lost}"
             for topic, p99, top, late, lost in zip(status.input_topics, status.latency_p99_s, status.latency_max_s,
                                                    status.late_inputs, status.lost_inputs, strict=True)]
    return "  " + "; ".join(parts) if parts else ""


def query_status(session: zenoh.Session, keys: Keys, service: str, instance: str,
                 timeout_s: float = STATUS_TIMEOUT_S) -> m.ServiceStatus | None:
    """Ask one service for its status (ready or not: a service answers from its start); None if it does not."""
    for reply in session.get(keys.svc_status(service, instance), timeout=timeout_s,
                             consolidation=zenoh.ConsolidationMode.NONE):
        if reply.ok is None:
            continue
        try:
            return m.decode(m.ServiceStatus, reply.ok.payload.to_bytes())
        except m.DecodeError:
            continue
    return None


def _answering(session: zenoh.Session, keys: Keys) -> set[tuple[str, str]]:
    """Every service answering on the status key, live or still getting ready."""
    found = set()
    for reply in session.get(keys.svc_status_all, timeout=STATUS_TIMEOUT_S,
                             consolidation=zenoh.ConsolidationMode.NONE):
        if reply.ok is not None:
            parts = str(reply.ok.key_expr).split("/")
            found.add((parts[-3], parts[-2]))
    return found


def show_status(args: argparse.Namespace) -> int:
    session = _open(args)
    if session is None:
        return 2
    keys = Keys(args.namespace)
    statuses: list[m.ServiceStatus] = []
    offsets: dict[tuple[str, str], float] = {}
    with session:
        querier = session.declare_querier(keys.svc_all)
        wait_matching(querier)
        querier.undeclare()
        alive = {keys.alive_parts(str(r.ok.key_expr)) for r in session.liveliness().get(keys.alive_all)
                 if r.ok is not None} - {None}
        for service, instance in sorted(alive | _answering(session, keys)):  # each by its own key
            asked_ns = wall_ns()
            status = query_status(session, keys, service, instance)
            if status is None:
                continue
            # its clock against ours: the reply was stamped about halfway through the round trip
            offsets[(status.service, status.instance)] = (status.stamp_ns - (asked_ns + wall_ns()) / 2) / NS_PER_S
            statuses.append(status)
    statuses.sort(key=lambda s: (s.service, s.instance))
    ready = [s for s in statuses if (s.service, s.instance) in alive]
    answered = {s.service for s in ready} | {f"{s.service}/{s.instance}" for s in ready}
    absent = [r for r in args.require if r not in answered]
    if args.json:
        print(json.dumps([{**dataclasses.asdict(s), "ready": (s.service, s.instance) in alive,
                           "clock_offset_s": round(offsets[(s.service, s.instance)], 4)} for s in statuses]))
    elif not statuses:
        print("no service answered")
    else:
        print(f"{'service':<12}{'instance':<16}{'in':>9}{'out':>9}{'bad':>6}{'stale':>7}{'dropped':>9}"
              f"{'overruns':>10}{'uptime':>9}{'clock':>10}")
        for s in statuses:
            offset_ms = offsets[(s.service, s.instance)] * 1000
            print(f"{s.service:<12}{s.instance:<16}{s.msgs_in:>9}{s.msgs_out:>9}{s.bad_inputs:>6}{s.stale_inputs:>7}"
                  f"{s.dropped_inputs:>9}{s.loop_overruns:>10}{s.uptime_s:>8.0f}s{offset_ms:>+8.0f}ms"
                  f"{_timeliness(s)}" + ("" if (s.service, s.instance) in alive else
                                         f"  not ready: {s.waiting_for or 'starting'}"))
    for (service, instance), offset in sorted(offsets.items()):
        if abs(offset) > CLOCK_WARN_S:
            print(f"swarmpath status: warning: {service}/{instance}'s clock is {abs(offset):.2f} s "
                  f"{'ahead of' if offset > 0 else 'behind'} this one (the safety rules correct up to "
                  f"{MAX_SKEW_S:g} s; set the hosts' time with chrony or PTP)", file=sys.stderr)
    if absent:
        print(f"swarmpath status: no answer (or not ready) from {', '.join(absent)}", file=sys.stderr)
        return 1
    return 0
