"""The fleet file of a real flight: Crazyswarm2's ``crazyflies.yaml`` as labs have it, checked against a scenario.

    fileversion: 3            # optional (older Crazyswarm2 files have none)
    robots:
      cf1: {enabled: true, uri: radio://0/80/2M/E7E7E7E701, initial_position: [-3.6, 1.5, 0.0], type: cf21}
    robot_types:
      cf21: {battery: {voltage_warning: 3.8, voltage_critical: 3.7}}
    all:
      firmware_params: {stabilizer: {estimator: 2}, commander: {enHighLevel: 1}}

Every key Crazyswarm2 defines is read (:mod:`~services.radio_bridge.fleet_schema`); the ones SwarmPath does not
act on are named in :attr:`Fleet.unused`, a key neither defines is an error naming the nearest known one.
Then against the scenario: every scenario drone present, enabled and a Crazyflie; on each Crazyradio one
channel and data rate (a dongle listens on one at a time); no address twice; each drone's initial position
within ``MAX_START_OFFSET_M`` of its start slot. Firmware parameters merge as Crazyswarm2 merges them: ``all``,
then the robot's type, then the robot, one parameter at a time. Every problem is one line naming the file
and the field. What each dongle carries is services/radio_bridge/radio_plan.py.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydantic import ValidationError

from services.radio_bridge.fleet_schema import (
    CRAZYFLIE_CONNECTION,
    FILE_VERSION,
    RADIO_URI,
    FirmwareParams,
    FleetFile,
    unknown_key_message,
    unused_keys_set,
)
from shared.files import read_limited
from shared.scenario import Scenario

MAX_START_OFFSET_M = 0.3
"""How far a drone's ``initial_position`` may be from its scenario start slot (x, y) [m]."""
MAX_FILE_BYTES = 1024 * 1024


class FleetError(ValueError):
    """A fleet file that cannot be flown; one line naming the file and the field."""


@dataclass(frozen=True)
class Drone:
    """One drone to fly: id, link URI, where it stands [m, world], its battery thresholds [V], and its firmware
    parameters merged from ``all``, its type and itself."""

    id: str
    uri: str
    initial_position: tuple[float, float, float]
    voltage_warning: float
    voltage_critical: float
    firmware_params: FirmwareParams
    mocap_orientation: bool = False
    """Whether mocap gives its orientation (its type's ``motion_capture``): its poses go with it, not its
    position alone (its yaw then comes from mocap, not its own estimator)."""
    param_origins: Mapping[str, str] = field(default_factory=dict)
    """Where in the fleet file each of its parameters was set, ``group.name``: ``all.firmware_params.group.name``
    (or its type's, or its own robot entry's, whichever won the merge)."""
    battery_monitored: bool = True
    """Whether its firmware reports its battery (``battery.monitored``): if not, no battery check, said once."""

    @property
    def dongle(self) -> str:
        """Which radio carries it: ``radio://0`` for Crazyradio 0, the URI itself for UDP."""
        match = RADIO_URI.fullmatch(self.uri)
        return f"radio://{match.group(1)}" if match else self.uri


@dataclass(frozen=True)
class Fleet:
    drones: tuple[Drone, ...]
    unused: tuple[str, ...] = ()
    """Keys the file sets that Crazyswarm2 defines and SwarmPath does not act on."""
    source: str = ""
    """The file it was read from (what a problem with one of its parameters names)."""

    @property
    def posed(self) -> frozenset[str]:
        """The drones whose mocap gives their orientation."""
        return frozenset(d.id for d in self.drones if d.mocap_orientation)

    def on_dongle(self, dongle: str) -> Fleet:
        """The drones ``dongle`` (``radio://N``) carries; none is an error naming the dongles there are."""
        drones = tuple(d for d in self.drones if d.dongle == dongle)
        if not drones:
            known = sorted({d.dongle for d in self.drones if d.dongle.startswith("radio://")})
            raise FleetError(f"--dongle {dongle}: no drone of the fleet is on it (its Crazyradios: "
                             f"{', '.join(known) or 'none'})")
        return Fleet(drones, self.unused, self.source)

    def dongles(self) -> list[str]:
        """The Crazyradios the fleet's drones are on (``radio://N``), in order."""
        return sorted({d.dongle for d in self.drones if d.dongle.startswith("radio://")})

    def unused_line(self) -> str:
        """``not used by SwarmPath: role, big_quad, ...`` (empty when every key set is used)."""
        return f"not used by SwarmPath: {', '.join(self.unused)}" if self.unused else ""


def load_fleet(path: str | Path, scenario: Scenario) -> Fleet:
    """Read ``path`` and check it against ``scenario``; :class:`FleetError` (one line) for anything wrong."""
    source = str(path)
    data = read_limited(path, MAX_FILE_BYTES, FleetError, "a fleet file")
    try:
        raw = yaml.safe_load(data.decode())
    except (yaml.YAMLError, UnicodeDecodeError, RecursionError):
        raise FleetError(f"{source}: not valid YAML") from None
    try:
        parsed = FleetFile.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(top level)"
        why = unknown_key_message(first["loc"]) if first["type"] == "extra_forbidden" else first["msg"]
        raise FleetError(f"{source}: {where}: {why}") from None
    if parsed.fileversion not in (None, FILE_VERSION):
        raise FleetError(f"{source}: fileversion: expected {FILE_VERSION} (or none), got {parsed.fileversion}")
    return _check(parsed, scenario, source)


def merge_params(*levels: FirmwareParams) -> FirmwareParams:
    """Firmware parameters of several levels, later ones winning parameter by parameter."""
    merged: dict[str, dict[str, int | float]] = {}
    for level in levels:
        for group, values in level.items():
            merged.setdefault(group, {}).update(values)
    return merged


def param_origins(*levels: tuple[str, FirmwareParams]) -> dict[str, str]:
    """``group.name``: where it was set (``all.firmware_params.group.name``), of levels (prefix, params) merged
    as :func:`merge_params` merges them (the later level wins)."""
    origins: dict[str, str] = {}
    for prefix, params in levels:
        for group, values in params.items():
            origins.update({f"{group}.{name}": f"{prefix}.{group}.{name}" for name in values})
    return origins


def _check(parsed: FleetFile, scenario: Scenario, source: str) -> Fleet:
    slots = dict(zip(scenario.drone_ids, scenario.start_slots(), strict=True))
    drones = []
    for drone_id in scenario.drone_ids:
        robot = parsed.robots.get(drone_id)
        if robot is None:
            raise FleetError(f"{source}: robots.{drone_id}: missing (scenario {scenario.name!r} flies it)")
        if not robot.enabled:
            raise FleetError(f"{source}: robots.{drone_id}: disabled, but scenario {scenario.name!r} flies it")
        kind = parsed.robot_types.get(robot.type)
        if kind is None:
            raise FleetError(f"{source}: robots.{drone_id}.type: no robot type {robot.type!r} in robot_types")
        if kind.connection != CRAZYFLIE_CONNECTION:
            raise FleetError(f"{source}: robot_types.{robot.type}.connection: {kind.connection!r} is not a "
                             f"Crazyflie, but scenario {scenario.name!r} flies {drone_id} as one")
        if kind.battery.voltage_critical >= kind.battery.voltage_warning:
            raise FleetError(f"{source}: robot_types.{robot.type}.battery: voltage_critical must be below "
                             "voltage_warning")
        offset = math.dist(robot.initial_position[:2], slots[drone_id][:2])
        if offset > MAX_START_OFFSET_M:
            raise FleetError(f"{source}: robots.{drone_id}.initial_position: {offset:.2f} m from its start slot "
                             f"({slots[drone_id][0]:.2f}, {slots[drone_id][1]:.2f}); at most {MAX_START_OFFSET_M} m")
        params = merge_params(parsed.all.firmware_params, kind.firmware_params, robot.firmware_params)
        origins = param_origins(("all.firmware_params", parsed.all.firmware_params),
                                (f"robot_types.{robot.type}.firmware_params", kind.firmware_params),
                                (f"robots.{drone_id}.firmware_params", robot.firmware_params))
        drones.append(Drone(drone_id, robot.uri, robot.initial_position, kind.battery.voltage_warning,
                            kind.battery.voltage_critical, params,
                            kind.motion_capture is not None and kind.motion_capture.gives_orientation, origins,
                            kind.battery.monitored))
    _check_links(drones, source)
    return Fleet(tuple(drones), unused_keys_set(parsed), source)


def _check_links(drones: list[Drone], source: str) -> None:
    seen: dict[str, str] = {}
    band: dict[str, tuple[str, str, str]] = {}
    packed_ids: dict[tuple[str, str, str], str] = {}
    for d in drones:
        match = RADIO_URI.fullmatch(d.uri)
        key = f"{match.group(1)}/{match.group(4).upper()}" if match else d.uri
        if key in seen:
            raise FleetError(f"{source}: robots.{d.id}.uri: same link as {seen[key]} ({d.uri})")
        seen[key] = d.id
        if match:
            tuned = (match.group(2), match.group(3), d.id)
            first = band.setdefault(match.group(1), tuned)
            if first[:2] != tuned[:2]:
                raise FleetError(f"{source}: robots.{d.id}.uri: Crazyradio {match.group(1)} is on channel "
                                 f"{first[0]} at {first[1]} for {first[2]}; one dongle cannot listen on "
                                 f"channel {tuned[0]} at {tuned[1]} too")
            # a packed broadcast names a drone by its address's last byte, and every drone on the channel hears it
            heard = (match.group(2), match.group(3), match.group(4)[-2:].upper())
            if heard in packed_ids:
                raise FleetError(f"{source}: robots.{d.id}.uri: its address ends in {heard[2]} as "
                                 f"{packed_ids[heard]}'s does on channel {heard[0]}: packed broadcasts could not "
                                 "tell them apart")
            packed_ids[heard] = d.id

