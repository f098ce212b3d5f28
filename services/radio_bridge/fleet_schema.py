"""The shape of Crazyswarm2's ``crazyflies.yaml``: every key it defines, as pydantic models.

Read from Crazyswarm2's shipped file (``crazyflie/config/crazyflies.yaml``) and its readers
(``crazyflie_server.py``, ``crazyflie_server.cpp``, ``crazyflie_sim``). Keys SwarmPath flies by are typed
and bounded; keys it does not use (logging topics, broadcasts, roles, reference frames, ...) are still
known by name, so a misspelt key anywhere is an error, never silently a default. :data:`UNUSED_KEYS`
names the keys SwarmPath accepts but does not act on.
"""

from __future__ import annotations

import difflib
import math
import re
import types
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator

FILE_VERSION = 3
"""The newest ``fileversion`` Crazyswarm2 writes; a file without one (older copies) reads the same."""
RADIO_URI = re.compile(r"radio://(\d+)/(\d+)/(250K|1M|2M)/([0-9A-Fa-f]{10})")
UDP_URI = re.compile(r"udp://[A-Za-z0-9.\-]+:\d{1,5}")
MAX_COORDINATE_M = 1000.0
CRAZYFLIE_CONNECTION = "crazyflie"
"""``robot_types.<type>.connection`` of a real Crazyflie (Crazyswarm2's default; other values are objects
tracked but not connected to)."""


def _number(value: Any) -> Any:
    """A firmware parameter value: YAML reads ``1e-3`` (no dot) as a string, so numbers in strings count."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"{value!r} is not a number") from None
        return int(number) if number.is_integer() and re.fullmatch(r"[+-]?\d+", value.strip()) else number
    if isinstance(value, int | float) and math.isfinite(value):
        return value
    raise ValueError("expected a finite number")


ParamValue = Annotated[int | float, BeforeValidator(_number)]
FirmwareParams = dict[str, dict[str, ParamValue]]
"""``group: {name: value}``, as cflib's ``param.set_value("group.name", value)`` takes them."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LogTopic(_Strict):
    frequency: float = Field(gt=0.0, description="log rate [Hz]")


class CustomLogTopic(_Strict):
    frequency: float = Field(gt=0.0, description="log rate [Hz]")
    vars: list[str] = Field(default_factory=list, description="firmware log variables, e.g. pm.vbat")


class DefaultLogTopics(_Strict):
    """Crazyswarm2's predefined log topics (remove one to disable it)."""

    pose: LogTopic | None = None
    status: LogTopic | None = None
    odom: LogTopic | None = None
    scan: LogTopic | None = None


class FirmwareLogging(_Strict):
    enabled: bool = False
    default_topics: DefaultLogTopics | None = None
    custom_topics: dict[str, CustomLogTopic] | None = None


SINGLE_MARKER = "default_single_marker"
"""Crazyswarm2's marker configuration of one marker a drone: its mocap gives a position, no orientation."""


class MotionCapture(_Strict):
    enabled: bool = True
    tracking: str = "librigidbodytracker"
    marker: str = ""
    dynamics: str = ""

    @property
    def gives_orientation(self) -> bool:
        """Whether mocap tracks the drone's orientation: a rigid body the mocap system's own software tracks
        (``tracking: vendor``) or one of several markers (any ``marker`` but the single one)."""
        return self.enabled and (self.tracking == "vendor" or self.marker not in ("", SINGLE_MARKER))


class Battery(_Strict):
    voltage_warning: float = Field(3.8, gt=2.5, lt=5.0, description="no take-off below this [V]")
    voltage_critical: float = Field(3.7, gt=2.5, lt=5.0, description="land after 2 s below this [V]")
    monitored: bool = Field(True, description="the firmware reports pm.vbat; false for one that has no battery "
                                              "monitor (the firmware in simulation): no battery checks, said once")


class Broadcasts(_Strict):
    num_repeats: int = Field(15, ge=0)
    delay_between_repeats_ms: float = Field(1.0, ge=0.0)


class RobotType(_Strict):
    battery: Battery = Battery()
    firmware_params: FirmwareParams = Field(default_factory=dict)
    connection: str = CRAZYFLIE_CONNECTION
    motion_capture: MotionCapture | None = None
    big_quad: bool = False
    firmware_logging: FirmwareLogging | None = None
    reference_frame: str | None = None


class Robot(_Strict):
    enabled: bool = True
    uri: str
    initial_position: tuple[float, float, float]
    type: str = "cf21"
    firmware_params: FirmwareParams = Field(default_factory=dict)
    role: str | None = None
    firmware_logging: FirmwareLogging | None = None
    reference_frame: str | None = None

    @field_validator("uri")
    @classmethod
    def _known_link(cls, uri: str) -> str:
        if not (RADIO_URI.fullmatch(uri) or UDP_URI.fullmatch(uri)):
            raise ValueError("expected radio://DONGLE/CHANNEL/250K|1M|2M/ADDRESS (10 hex digits) or udp://HOST:PORT")
        return uri

    @field_validator("initial_position")
    @classmethod
    def _finite(cls, p: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(v) and abs(v) <= MAX_COORDINATE_M for v in p):
            raise ValueError("coordinates must be finite and within 1 km")
        return p


class AllRobots(_Strict):
    firmware_params: FirmwareParams = Field(default_factory=dict)
    firmware_logging: FirmwareLogging | None = None
    broadcasts: Broadcasts | None = None
    reference_frame: str | None = None


class FleetFile(_Strict):
    fileversion: int | None = None
    robots: dict[str, Robot]
    robot_types: dict[str, RobotType] = Field(default_factory=lambda: {"cf21": RobotType()})
    all: AllRobots = AllRobots()
    relative: bool | None = None


UNUSED_KEYS: dict[type[BaseModel], tuple[str, ...]] = {
    FleetFile: ("relative",),
    Robot: ("role", "firmware_logging", "reference_frame"),
    RobotType: ("big_quad", "firmware_logging", "reference_frame"),
    AllRobots: ("firmware_logging", "broadcasts", "reference_frame"),
}
"""Keys Crazyswarm2 defines that SwarmPath reads but does not act on (its own logging, broadcasts and
frames are its own; the mocap system is ``--mocap``'s, and of ``motion_capture`` only whether it gives a
drone's orientation counts: then its poses are broadcast with it)."""


def unused_keys_set(parsed: FleetFile) -> tuple[str, ...]:
    """The unused keys the file sets anywhere, each named once, in the order of the file's levels."""
    found: list[str] = []

    def note(model: BaseModel) -> None:
        for name in UNUSED_KEYS.get(type(model), ()):
            if name in model.model_fields_set and name not in found:
                found.append(name)

    for robot in parsed.robots.values():
        note(robot)
    for kind in parsed.robot_types.values():
        note(kind)
    note(parsed.all)
    note(parsed)
    return tuple(found)


def _models_in(annotation: Any) -> Any:
    """The one model or dict inside ``X | None``, else ``annotation`` itself."""
    if get_origin(annotation) in (Union, types.UnionType):
        inner = [a for a in get_args(annotation) if a is not type(None)]
        return inner[0] if len(inner) == 1 else annotation
    return annotation


def known_keys_at(loc: tuple[str | int, ...]) -> tuple[str, ...]:
    """The keys the file may have at ``loc`` (a pydantic error location, the unknown key's parent)."""
    current: Any = FleetFile
    for part in loc:
        current = _models_in(current)
        if isinstance(current, type) and issubclass(current, BaseModel):
            field = current.model_fields.get(str(part))
            if field is None:
                return ()
            current = field.annotation
        elif get_origin(current) is dict:
            current = get_args(current)[1]
        else:
            return ()
    current = _models_in(current)
    if isinstance(current, type) and issubclass(current, BaseModel):
        return tuple(current.model_fields)
    return ()


def unknown_key_message(loc: tuple[str | int, ...]) -> str:
    """``unknown key (did you mean X?)``, or the keys known there when none is close."""
    known = known_keys_at(loc[:-1])
    close = difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.6)
    if close:
        return f"unknown key (did you mean {close[0]}?)"
    return f"unknown key (known here: {', '.join(known)})" if known else "unknown key"
