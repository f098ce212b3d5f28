"""``swarmpath``: the umbrella command.

    swarmpath run SCENARIO [--record F] [--json] ...   fly a mission, every service its own process
    swarmpath router [--listen ENDPOINT]               a Zenoh router
    swarmpath cmd takeoff|start|pause|land|estop        send a mission command
    swarmpath status                                   every service's counters
    swarmpath planner|follower|mocap|radio|dashboard   run one service (same flags as swarmpath-<name>)
"""

from __future__ import annotations

import argparse
import sys

SERVICES = {
    "planner": "services.planner.__main__",
    "follower": "services.follower.__main__",
    "mocap": "services.mocap_bridge.__main__",
    "radio": "services.radio_bridge.__main__",
    "dashboard": "services.dashboard.__main__",
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in SERVICES:
        import importlib

        return importlib.import_module(SERVICES[argv[0]]).main(argv[1:])
    if argv and argv[0] == "router":
        from swarmpath import router

        return router.main(argv[1:])

    from swarmpath import commands, run

    parser = argparse.ArgumentParser(prog="swarmpath", description="SwarmPath: APF leader + impedance swarm")
    sub = parser.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")
    run.add_run_args(sub.add_parser("run", help="fly a scenario with every service as a process"))
    sub.add_parser("router", help="run a Zenoh router")
    commands.add_cmd_args(sub.add_parser("cmd", help="send a mission command"))
    commands.add_status_args(sub.add_parser("status", help="show every service's counters"))
    for name in SERVICES:
        sub.add_parser(name, help=f"run the {name} service")
    args = parser.parse_args(argv)
    if args.subcommand == "cmd":
        return commands.send_command(args)
    if args.subcommand == "status":
        return commands.show_status(args)
    return run.run(args)
