"""``swarmpath-mocap``: motion-capture ingest (``--source sim``: the simulator's ground truth)."""

from __future__ import annotations

import sys

from services.mocap_bridge.node import MocapNode
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath motion-capture bridge")
    parser.add_argument("--source", choices=("sim",), default="sim", help="pose source (default %(default)s)")
    parser.add_argument("--rate", type=float, default=100.0, help="frame rate [Hz] (default %(default)s)")
    args = parser.parse_args(argv)
    if not 0 < args.rate <= 1000:
        parser.error("--rate must be in (0, 1000]")
    return run_service("mocap", args, lambda ctx: MocapNode(ctx, args.rate))


if __name__ == "__main__":
    sys.exit(main())
