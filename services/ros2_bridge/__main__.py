"""``swarmpath-ros2``: the swarm as ROS 2 sees it (poses, leader, setpoints, RViz markers, diagnostics), and, with
``--ros2-commands``, ROS 2's take-off, start, land and emergency-stop calls (services/ros2_bridge/)."""

from __future__ import annotations

import sys

from shared.ros2 import COMMANDS_HELP, NETWORK_HELP, discovery_range, ros2_missing
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath ROS 2 bridge", prog="swarmpath-ros2")
    parser.add_argument("--pose-rate", type=float, default=30.0, metavar="HZ",
                        help="each drone's own pose and setpoint topics, and the leader's [Hz] (default %(default)s)")
    parser.add_argument("--ros2-commands", action="store_true", help=COMMANDS_HELP)
    parser.add_argument("--ros2-network", action="store_true", help=NETWORK_HELP)
    args = parser.parse_args(argv)
    if not 0.1 <= args.pose_rate <= 1000.0:
        parser.error("--pose-rate must be within 0.1..1000 Hz")
    if (missing := ros2_missing()) is not None:
        print(f"swarmpath-ros2: {missing}", file=sys.stderr)
        return 2

    def make(ctx):
        from services.ros2_bridge.node import Ros2Node
        from services.ros2_bridge.rclpy_adapter import RclpyPort

        ctx.log.info("%s; commands from ROS 2 %s", discovery_range(args.ros2_network),
                     "on (/swarmpath/takeoff, start, land, estop)" if args.ros2_commands else "off")
        def port(on_command):
            made = RclpyPort(on_command)
            made.declare(ctx.scenario.drone_ids)
            return made

        return Ros2Node(ctx, port, args.pose_rate, args.ros2_commands)

    return run_service("ros2", args, make)


if __name__ == "__main__":
    sys.exit(main())
