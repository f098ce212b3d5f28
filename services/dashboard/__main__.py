"""``swarmpath-dashboard``: HTTP status of the swarm and an MCAP recording of the bus."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from services.dashboard.node import DashboardNode
from services.dashboard.recordings import StorageLimits
from services.dashboard.settings import DashboardSettings
from shared.runtime import run_service, service_parser

MB = 1024 * 1024


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath dashboard and recorder", prog="swarmpath-dashboard", scenario_required=False)
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default %(default)s)")
    parser.add_argument("--port", type=int, default=8080, help="HTTP port (default %(default)s)")
    parser.add_argument("--allowed-host", action="append", default=[], metavar="NAME",
                        help="another Host name the dashboard answers to, repeatable (loopback names and the "
                             "--host address always are); browsers' Origin must name one of them too")
    parser.add_argument("--record", metavar="FILE.mcap", help="start recording to this (new) file at once")
    parser.add_argument("--record-now", action="store_true",
                        help="start recording at once, to a new uniquely named file in --record-dir")
    parser.add_argument("--record-dir", default="runs", help="where recordings go (default %(default)s)")
    parser.add_argument("--rotate-mb", type=float, default=512, help="start a new file past this size [MB]")
    parser.add_argument("--max-total-mb", type=float, default=8192,
                        help="stop recording once the recordings in --record-dir total this much [MB] "
                             "(default %(default)s)")
    parser.add_argument("--min-free-mb", type=float, default=512,
                        help="stop recording when the disk has less than this free [MB] (default %(default)s)")
    parser.add_argument("--max-clients", type=int, default=16, help="live WebSocket clients at most (default 16)")
    parser.add_argument("--update-hz", type=float, default=DashboardSettings.update_hz,
                        help="live page updates per second at most (default %(default)s; a page that draws "
                             "slower gets fewer, never older ones)")
    parser.add_argument("--token", default=os.environ.get("SWARMPATH_TOKEN"),
                        help="bearer token for the controls (default: $SWARMPATH_TOKEN, else a random one, printed)")
    args = parser.parse_args(argv)
    if not 0 < args.port < 65536:
        parser.error("--port must be 1..65535")
    for flag in ("rotate_mb", "max_total_mb", "max_clients", "update_hz"):
        if not getattr(args, flag) > 0:  # NaN too
            parser.error(f"--{flag.replace('_', '-')} must be positive")
    if args.min_free_mb < 0:
        parser.error("--min-free-mb must not be negative")
    if args.record and args.record_now:
        parser.error("--record FILE and --record-now exclude each other")
    if args.token is not None and len(args.token) < 16:
        parser.error("--token (or $SWARMPATH_TOKEN) must be at least 16 characters")
    extra = {"token": args.token, "token_generated": False} if args.token else {}
    settings = DashboardSettings(host=args.host, port=args.port, allowed_hosts=tuple(args.allowed_host),
                                 record_dir=Path(args.record_dir),
                                 record_path=Path(args.record) if args.record else None,
                                 record_now=args.record_now,
                                 rotate_bytes=int(args.rotate_mb * MB), max_ws_clients=args.max_clients,
                                 storage=StorageLimits(int(args.max_total_mb * MB), int(args.min_free_mb * MB)),
                                 update_hz=args.update_hz, **extra)
    return run_service("dashboard", args, lambda ctx: DashboardNode(ctx, settings))


if __name__ == "__main__":
    sys.exit(main())
