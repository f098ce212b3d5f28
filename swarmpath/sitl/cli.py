"""``swarmpath sitl SCENARIO --connect ENDPOINT --crazyflies-out FILE``: the real Crazyflie firmware in the loop,
a lab's rehearsal before hardware day.

Builds ``cf2`` if the cache lacks it (swarmpath/sitl/build.py), starts one firmware process per drone at
the scenario's start slots, each behind the physics bridge (swarmpath/sitl/bridge.py), writes a fleet file
of their ``udp://`` links, publishes the bodies' truth on ``{ns}/sim/truth`` for ``--mocap sim``, prints
``swarmpath-sitl: ready`` and runs until SIGTERM or SIGINT, which stop every process it started. Then:

    swarmpath run SCENARIO --backend cflib --crazyflies FILE --mocap sim --connect ENDPOINT
"""

from __future__ import annotations

import argparse
import ctypes
import itertools
import logging
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import yaml

from shared import messages as m
from shared.clock import wall_ns
from shared.keys import Keys
from shared.realtime import raise_priority
from shared.runtime import add_realtime_arg
from shared.scenario import load_scenario_or_report
from shared.zenoh_config import ZenohConfigError, add_zenoh_args, config_from_args, open_session
from swarmpath.sitl.bridge import SitlDrone, run_bridge
from swarmpath.sitl.build import FirmwareBuildError, build

log = logging.getLogger("swarmpath.sitl")

READY_LINE = "swarmpath-sitl: ready"
PROG = "swarmpath sitl"
CALIBRATED_TIMEOUT_S = 20.0
"""How long a firmware may take to say hello and find its gyro's bias (about 1 s of still IMU; more beside a
busy flight) [s]."""
STOP_TIMEOUT_S = 5.0
PR_SET_PDEATHSIG = 1
CONTROLLERS = {"pid": 1, "mellinger": 2}
"""The firmware's ``stabilizer.controller`` values."""


def add_sitl_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO.yaml")
    parser.add_argument("--crazyflies-out", required=True, metavar="FILE.yaml",
                        help="where to write the fleet file of the simulated drones' udp:// links")
    parser.add_argument("--drones", type=int, metavar="N", help="fly only the scenario's first N drones "
                                                                "(default: all; each firmware costs ~0.4 core)")
    parser.add_argument("--controller", choices=tuple(CONTROLLERS), default="pid",
                        help="the firmware's controller, written to the fleet file (default %(default)s)")
    parser.add_argument("--log-dir", metavar="DIR", help="each firmware's output as DIR/ID.log "
                                                         "(default: a temporary folder, removed at the end)")
    add_realtime_arg(parser)  # the bridge and the firmware stand for the drones' own processors
    add_zenoh_args(parser)


def fleet_file(drones: Sequence[SitlDrone], controller: str) -> dict:
    """The Crazyswarm2-shaped fleet file of the simulated drones (no battery monitor in this firmware)."""
    return {
        "fileversion": 3,
        "robots": {d.drone_id: {"enabled": True, "uri": d.uri, "type": "cf2_sitl",
                                "initial_position": [round(float(v), 4) for v in d.start]} for d in drones},
        "robot_types": {"cf2_sitl": {"motion_capture": {"marker": "default_single_marker", "dynamics": "default"},
                                     "battery": {"monitored": False}}},
        "all": {"firmware_params": {"stabilizer": {"estimator": 2, "controller": CONTROLLERS[controller]},
                                    "commander": {"enHighLevel": 1},
                                    "locSrv": {"extPosStdDev": 0.001, "extQuatStdDev": 0.05}}},
    }


def _killed_with_us() -> None:
    """In the child before it runs: SIGKILL when ``swarmpath sitl`` dies however it dies (a firmware on an assert
    spins forever rather than exiting, and nothing else would end it)."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


class Firmwares:
    """The ``cf2`` processes, one per drone, each in a session of its own; stopped by pid (an assert in the
    firmware spins instead of exiting)."""

    def __init__(self, binary: Path, log_dir: Path) -> None:
        self.binary, self.log_dir = binary, log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, drone: SitlDrone) -> None:
        with open(self.log_dir / f"{drone.drone_id}.log", "wb") as out:
            self.procs[drone.drone_id] = subprocess.Popen(
                [str(self.binary), str(drone.firmware_port), drone.host], stdin=subprocess.DEVNULL, stdout=out,
                stderr=subprocess.STDOUT, cwd=self.log_dir, start_new_session=True, preexec_fn=_killed_with_us)

    def exited(self) -> list[str]:
        return [f"{i} (exit {p.returncode})" for i, p in self.procs.items() if p.poll() is not None]

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for proc in self.procs.values():
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _wait_calibrated(drones: Sequence[SitlDrone], firmwares: Firmwares, stop: threading.Event) -> str:
    """Empty once every firmware has said hello and found its gyro bias; else why not."""
    deadline = time.monotonic() + CALIBRATED_TIMEOUT_S
    while not all(d.calibrated for d in drones):
        if gone := firmwares.exited():
            return f"firmware exited: {', '.join(gone)} (see its log in the log folder)"
        if stop.wait(0.05):
            return "stopped"
        if time.monotonic() > deadline:
            slow = [d.drone_id for d in drones if not d.calibrated]
            return f"{', '.join(slow)}: no word from the firmware in {CALIBRATED_TIMEOUT_S:.0f} s"
    return ""


def sitl(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    scenario = load_scenario_or_report(args.scenario, PROG)
    if scenario is None:
        return 2
    if args.drones is not None and not 1 <= args.drones <= len(scenario.drone_ids):
        print(f"{PROG}: --drones {args.drones}: the scenario flies 1 to {len(scenario.drone_ids)}", file=sys.stderr)
        return 2
    ids = scenario.drone_ids[: args.drones] if args.drones else scenario.drone_ids
    try:
        keys = Keys(args.namespace)
        conf = config_from_args(args)
        binary = build()
    except (ZenohConfigError, ValueError, FirmwareBuildError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2 if not isinstance(exc, FirmwareBuildError) else 1
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    priority = raise_priority("sitl", args.realtime)  # before any thread or child: they inherit it
    log.info("%s", priority.describe("sitl"))
    session = open_session(conf, "swarmpath sitl")
    if session is None:
        return 1
    with tempfile.TemporaryDirectory(prefix="swarmpath-sitl-") as tmp, session:
        log_dir = Path(args.log_dir or tmp)
        log_dir.mkdir(parents=True, exist_ok=True)
        starts = dict(zip(scenario.drone_ids, scenario.start_slots(), strict=True))
        drones: list[SitlDrone] = []
        try:
            drones.extend(SitlDrone(i, starts[i], seed=n) for n, i in enumerate(ids))
        except OSError as exc:
            for drone in drones:
                drone.close()
            print(f"{PROG}: {exc}", file=sys.stderr)
            return 1
        firmwares = Firmwares(binary, log_dir)
        truth = session.declare_publisher(keys.sim_truth)
        seq = itertools.count()

        def publish(bodies: Sequence[SitlDrone]) -> None:
            truth.put(m.encode(m.SimTruth(stamp_ns=wall_ns(), seq=next(seq), ids=tuple(d.drone_id for d in bodies),
                                          positions=tuple(tuple(d.body.position.tolist()) for d in bodies),
                                          velocities=tuple(tuple(d.body.velocity.tolist()) for d in bodies))))

        bridge_stop = threading.Event()
        bridge = threading.Thread(target=run_bridge, args=(drones, bridge_stop, publish), name="sitl-bridge")
        try:
            bridge.start()
            for drone in drones:
                firmwares.start(drone)
            problem = _wait_calibrated(drones, firmwares, stop)
            if problem and problem != "stopped":
                print(f"{PROG}: {problem}", file=sys.stderr)
                return 1
            out = Path(args.crazyflies_out)
            out.write_text("# written by swarmpath sitl: the real firmware behind a physics bridge\n"
                           + yaml.safe_dump(fleet_file(drones, args.controller), sort_keys=False))
            print(f"{READY_LINE}: {len(drones)} firmware(s), fleet file {out}", flush=True)
            while not stop.wait(0.2):
                if gone := firmwares.exited():
                    print(f"{PROG}: firmware exited: {', '.join(gone)}", file=sys.stderr)
                    return 1
            return 0
        except OSError as exc:
            print(f"{PROG}: {exc}", file=sys.stderr)
            return 1
        finally:
            firmwares.stop()
            bridge_stop.set()
            if bridge.is_alive():
                bridge.join(STOP_TIMEOUT_S)
            for drone in drones:
                drone.close()
            log.info("stopped %d firmware(s)", len(drones))
