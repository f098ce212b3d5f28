"""``swarmpath-dashboard``: HTTP status of the swarm and an MCAP recording of the bus."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from services.dashboard.node import DashboardNode
from services.dashboard.settings import DashboardSettings
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath dashboard and recorder", scenario_required=False)
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default %(default)s)")
    parser.add_argument("--port", type=int, default=8080, help="HTTP port (default %(default)s)")
    parser.add_argument("--record", metavar="FILE.mcap", help="start recording to this file at once")
    parser.add_argument("--record-dir", default="runs", help="where recordings go (default %(default)s)")
    parser.add_argument("--rotate-mb", type=float, default=512, help="start a new file past this size [MB]")
    parser.add_argument("--token", default=os.environ.get("SWARMPATH_TOKEN"),
                        help="bearer token for the controls (default: $SWARMPATH_TOKEN, else a random one, printed)")
    args = parser.parse_args(argv)
    if not 0 < args.port < 65536:
        parser.error("--port must be 1..65535")
    if args.rotate_mb <= 0:
        parser.error("--rotate-mb must be positive")
    extra = {"token": args.token} if args.token else {}
    settings = DashboardSettings(host=args.host, port=args.port, record_dir=Path(args.record_dir),
                                 record_path=Path(args.record) if args.record else None,
                                 rotate_bytes=int(args.rotate_mb * 1024 * 1024), **extra)
    return run_service("dashboard", args, lambda ctx: DashboardNode(ctx, settings))


if __name__ == "__main__":
    sys.exit(main())
