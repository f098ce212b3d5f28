"""``swarmpath-follower``: impedance followers for one drone or a group of drones."""

from __future__ import annotations

import sys

from services.follower.node import FollowerNode
from shared.keys import check_name, group_instance
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath impedance follower", prog="swarmpath-follower")
    parser.add_argument("--drones", metavar="ID[,ID...]", help="drones this process serves (default: all)")
    args = parser.parse_args(argv)
    drone_ids: list[str] | None = None
    if args.drones:
        drone_ids = [d.strip() for d in args.drones.split(",") if d.strip()]
        try:
            for d in drone_ids:
                check_name("drone id", d)
        except ValueError as exc:
            parser.error(str(exc))

    def make(ctx):
        ids = drone_ids or list(ctx.scenario.drone_ids)
        if args.instance == "main":
            ctx.instance = group_instance(ids)
        return FollowerNode(ctx, ids)

    return run_service("follower", args, make)


if __name__ == "__main__":
    sys.exit(main())
