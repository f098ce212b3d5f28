"""``swarmpath-dashboard``: HTTP status of the swarm and an MCAP recording of the bus."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from services.dashboard.node import DashboardNode
from services.dashboard.settings import DashboardSettings
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath dashboard and recorder", scenario_required=False)
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default %(default)s)")
    parser.add_argument("--port", type=int, default=8080, help="HTTP port (default %(default)s)")
    parser.add_argument("--record", metavar="FILE.mcap", help="record to this file (default runs/<time>.mcap)")
    parser.add_argument("--no-record", action="store_true", help="do not record")
    args = parser.parse_args(argv)
    if not 0 < args.port < 65536:
        parser.error("--port must be 1..65535")
    record = None if args.no_record else Path(args.record or time.strftime("runs/swarmpath-%Y%m%dT%H%M%S.mcap"))
    settings = DashboardSettings(host=args.host, port=args.port, record_path=record)
    return run_service("dashboard", args, lambda ctx: DashboardNode(ctx, settings))


if __name__ == "__main__":
    sys.exit(main())
