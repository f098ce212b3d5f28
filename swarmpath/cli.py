"""``swarmpath``: the umbrella command.

    swarmpath run SCENARIO [--record F] [--json] ...    fly a mission, every service its own process
    swarmpath experiment SCENARIO [--method apf] ...    one deterministic offline run (virtual clock)
    swarmpath sweep SCENARIO --set impedance.damping=12.5,12.6 ...   a parameter grid, offline
    swarmpath report FILE.mcap [--compare OTHER.mcap]   summary of a recording; APE between two
    swarmpath review FILE.mcap [--port P]              look back on a recording in the browser
    swarmpath replay FILE.mcap [--rate R] [--topics G ...]   publish a recording back onto Zenoh
    swarmpath export-foxglove IN.mcap OUT.mcap          a copy with Foxglove schemas (3D scene)
    swarmpath forest --seed N --obstacles K [--out F]   a random pole-forest scenario
    swarmpath router [--listen ENDPOINT]                a Zenoh router
    swarmpath cmd takeoff|start|pause|land|estop        send a mission command
    swarmpath status                                    every service's counters
    swarmpath bench [--drones 4,16,50,200]              the live stack's latency, losses and CPU
    swarmpath secure init DIR [--hosts NAME=ADDR ...]   certificates and configs for a secured bus
    swarmpath sitl SCENARIO --crazyflies-out F          the real firmware in the loop, for --backend cflib
    swarmpath planner|follower|mocap|radio|dashboard    run one service (same flags as swarmpath-<name>)
"""

from __future__ import annotations

import importlib
import os
import sys

from shared.argparsing import OneLineParser

SERVICES = {
    "planner": "services.planner.__main__",
    "follower": "services.follower.__main__",
    "mocap": "services.mocap_bridge.__main__",
    "radio": "services.radio_bridge.__main__",
    "dashboard": "services.dashboard.__main__",
    "ros2": "services.ros2_bridge.__main__",
}

# subcommand: (module, function adding its arguments, function running it, help)
COMMANDS = {
    "run": ("swarmpath.live.run", "add_run_args", "run", "fly a scenario with every service as a process"),
    "experiment": ("swarmpath.offline.experiment", "add_experiment_args", "experiment",
                   "one deterministic offline run"),
    "sweep": ("swarmpath.offline.sweep", "add_sweep_args", "sweep", "run a parameter grid offline"),
    "report": ("swarmpath.analysis.report", "add_report_args", "report", "summarise a recording, compare two"),
    "review": ("swarmpath.analysis.review", "add_review_args", "review",
               "look back on a recording in the browser: timeline, events, plots"),
    "replay": ("swarmpath.analysis.replay", "add_replay_args", "replay", "publish a recording back onto Zenoh"),
    "export-foxglove": ("swarmpath.analysis.foxglove_export", "add_export_args", "export_foxglove",
                        "write a copy Foxglove shows as a 3D scene"),
    "export-rosbag": ("swarmpath.analysis.rosbag_export", "add_export_rosbag_args", "export_rosbag",
                      "write a rosbag2 bag (MCAP storage) with the live ROS 2 bridge's topics"),
    "forest": ("swarmpath.scenes.cli", "add_forest_args", "forest", "write a random pole-forest scenario"),
    "cmd": ("swarmpath.live.commands", "add_cmd_args", "send_command", "send a mission command"),
    "status": ("swarmpath.live.commands", "add_status_args", "show_status", "show every service's counters"),
    "bench": ("swarmpath.bench.live", "add_bench_args", "bench",
              "measure the live stack: latency, losses and CPU at 4-200 drones, against the bus's floor"),
    "check": ("swarmpath.live.check", "add_check_args", "check",
              "preflight: every Crazyflie and the mocap, not flying"),
    "sitl": ("swarmpath.sitl.cli", "add_sitl_args", "sitl",
             "the real Crazyflie firmware in the loop: a firmware process and physics bridge per drone, on udp://"),
    "secure": ("swarmpath.secure.certificates", "add_secure_args", "secure",
               "write certificates and Zenoh configs for a bus with mutual TLS and access control"),
}


def main(argv: list[str] | None = None) -> int:
    try:
        return _dispatch(sys.argv[1:] if argv is None else argv)
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


def _dispatch(argv: list[str]) -> int:
    if argv and argv[0] in SERVICES:
        return importlib.import_module(SERVICES[argv[0]]).main(argv[1:])
    if argv and argv[0] == "router":
        return importlib.import_module("swarmpath.live.router").main(argv[1:])
    if argv and argv[0] in COMMANDS:  # import only what the command needs: start-up time counts
        module_name, add_args, run, help_text = COMMANDS[argv[0]]
        module = importlib.import_module(module_name)
        parser = OneLineParser(prog=f"swarmpath {argv[0]}", description=help_text)
        getattr(module, add_args)(parser)
        return getattr(module, run)(parser.parse_args(argv[1:]))
    parser = OneLineParser(prog="swarmpath", description="SwarmPath: APF leader + impedance swarm",
                                     epilog="run 'swarmpath COMMAND -h' for a command's flags")
    sub = parser.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")
    for name, (*_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text)
    sub.add_parser("router", help="run a Zenoh router")
    for name in SERVICES:
        sub.add_parser(name, help=f"run the {name} service")
    parser.parse_args(argv)
    return 2
