"""``swarmpath router``: a Zenoh router in a Python process (no zenohd binary needed)."""

from __future__ import annotations

import sys

from shared.argparsing import OneLineParser
from shared.runtime import add_realtime_arg, enter_realtime, setup_logging, stop_on_signals
from shared.zenoh_config import DEFAULT_ROUTER, ZenohConfigError, listen_endpoints, open_session, zenoh_config

READY_LINE = "swarmpath-router: ready"


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="swarmpath router", description="Run a Zenoh router.")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help=f"endpoint to listen on, repeatable (default: the config file's, else {DEFAULT_ROUTER})")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT", help="other routers to connect to")
    parser.add_argument("--zenoh-config", metavar="FILE.json5", help="Zenoh configuration file loaded first")
    add_realtime_arg(parser)
    args = parser.parse_args(argv)
    try:
        conf = zenoh_config(args.connect, args.listen, "router", args.zenoh_config)  # the file's endpoints count
        endpoints = listen_endpoints(conf)
    except ZenohConfigError as exc:
        print(f"swarmpath router: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals("router")
    setup_logging("INFO")
    enter_realtime("router", args.realtime)  # before the session: its threads inherit the class
    session = open_session(conf, "swarmpath router")
    if session is None:
        return 1
    with session:
        print(f"{READY_LINE} on {', '.join(endpoints)}", flush=True)
        while not stop.wait(0.1):  # a timed wait, so the signal handler gets to run promptly
            pass
    return 0
