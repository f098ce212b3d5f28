"""``swarmpath-planner``: the APF virtual leader as a Zenoh service."""

from __future__ import annotations

import sys

from services.planner.node import PlannerNode
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    args = service_parser("SwarmPath APF virtual leader", prog="swarmpath-planner").parse_args(argv)
    return run_service("planner", args, PlannerNode)


if __name__ == "__main__":
    sys.exit(main())
