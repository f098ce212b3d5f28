"""What a Crazyflie's firmware says it has, checked before anything is written to it. Pure: no cflib, no bus.

After connecting, cflib holds the firmware's own tables of contents: every parameter with its type and
access, every log variable. The fleet file's parameters (and SwarmPath's own) are looked up there first: a
name the firmware lacks, a value its type cannot hold, or a read-only parameter is a :class:`FirmwareProblem`
naming the drone, the parameter, where it was set and the firmware's nearest names, never cflib's
``KeyError``. The status log block's variables are looked up the same way. What a firmware of an older CRTP
protocol cannot do is said once (:func:`protocol_notes`).
"""

from __future__ import annotations

import difflib
import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

INTEGER_RANGES = {"uint8_t": (0, 2**8 - 1), "uint16_t": (0, 2**16 - 1), "uint32_t": (0, 2**32 - 1),
                  "uint64_t": (0, 2**64 - 1), "int8_t": (-(2**7), 2**7 - 1), "int16_t": (-(2**15), 2**15 - 1),
                  "int32_t": (-(2**31), 2**31 - 1), "int64_t": (-(2**63), 2**63 - 1)}
"""What each of the firmware's integer parameter types holds (cflib's ``ParamTocElement.types``)."""
FLOAT_FORMATS = {"float": "<f", "double": "<d", "FP16": "<e"}
"""The floating-point types and how they are packed (a value comes back rounded to the type)."""
FP16_MAX = 65504.0
NEAREST_SHOWN = 3
NEAREST_CUTOFF = 0.6
"""How alike a name must be to be offered as the one meant (difflib's ratio)."""
SUPERVISOR_PROTOCOL = 12
"""The CRTP protocol version cflib's supervisor commands (arming, emergency stop) need; below it cflib sends the
older platform and localization packets."""
BATTERY_VARIABLE = "pm.vbat"
STATUS_VARIABLES = {BATTERY_VARIABLE: "battery checks need it", "supervisor.info": "arming and lock state come from it"}
"""The status log block's variables, and why each matters."""


@dataclass(frozen=True)
class ParamEntry:
    """One parameter of a firmware's table: its C type (``uint8_t``, ``float``, ...) and whether it is read-only."""

    ctype: str
    read_only: bool = False


@dataclass(frozen=True)
class FirmwareProblem:
    """Something a drone's firmware cannot take: ``subject`` (a parameter or log variable), ``where`` it was set
    (``all.firmware_params.pid_attitude.ptch_kd``, ``locSrv.extPosStdDev (SwarmPath's own)``), and why."""

    drone_id: str
    subject: str
    where: str
    why: str

    def line(self) -> str:
        return f"{self.drone_id}: {self.where}: {self.why}"


def nearest(name: str, known: Iterable[str]) -> list[str]:
    """The firmware's names closest to ``name``: within its group first (a misspelt name), then anywhere."""
    known = list(known)
    group = name.partition(".")[0]
    same_group = [k for k in known if k.partition(".")[0] == group]
    found = difflib.get_close_matches(name, same_group, NEAREST_SHOWN, NEAREST_CUTOFF)
    return found or difflib.get_close_matches(name, known, NEAREST_SHOWN, NEAREST_CUTOFF)


def value_problem(value: float, entry: ParamEntry) -> str | None:
    """Why ``value`` cannot be written to a parameter of ``entry``'s type (None: it can)."""
    if entry.read_only:
        return "read-only in this firmware"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return f"{value!r} is not a finite number"
    limits = INTEGER_RANGES.get(entry.ctype)
    if limits is not None:
        if isinstance(value, float) and not value.is_integer():
            return f"{value:g} is not a whole number, and the firmware's {entry.ctype} holds only those"
        if not limits[0] <= value <= limits[1]:
            return f"{value:g} is outside {entry.ctype}'s {limits[0]}..{limits[1]}"
        return None
    if entry.ctype == "FP16" and abs(value) > FP16_MAX:
        return f"{value:g} is outside FP16's range (+-{FP16_MAX:g})"
    if entry.ctype not in FLOAT_FORMATS:
        return f"its type {entry.ctype} is one SwarmPath cannot write"
    return None


def check_params(drone_id: str, wanted: Mapping[str, float], origins: Mapping[str, str],
                 toc: Mapping[str, ParamEntry]) -> list[FirmwareProblem]:
    """Every parameter of ``wanted`` (``group.name: value``) looked up in the firmware's table ``toc``;
    ``origins`` says where each was set (a name missing from it is SwarmPath's own)."""
    problems = []
    for name, value in wanted.items():
        where = origins.get(name, f"{name} (SwarmPath's own)")
        entry = toc.get(name)
        if entry is None:
            close = nearest(name, toc)
            problems.append(FirmwareProblem(drone_id, name, where, "the firmware has no such parameter"
                                            + (f" (nearest: {', '.join(close)})" if close else "")))
            continue
        why = value_problem(value, entry)
        if why is not None:
            problems.append(FirmwareProblem(drone_id, name, where, why))
    return problems


def check_log_variables(drone_id: str, toc: Iterable[str], battery_monitored: bool = True) -> list[FirmwareProblem]:
    """The status block's variables looked up in the firmware's log table ``toc`` (``group.name``); without a
    battery monitor (the fleet file's ``battery.monitored: false``) ``pm.vbat`` is not looked for."""
    known = set(toc)
    problems = []
    for name, why in STATUS_VARIABLES.items():
        if name == BATTERY_VARIABLE and not battery_monitored:
            continue
        if name not in known:
            close = nearest(name, known)
            problems.append(FirmwareProblem(drone_id, name, f"{name} (the status log block)",
                                            f"the firmware has no such log variable: {why}"
                                            + (f" (nearest: {', '.join(close)})" if close else "")))
    return problems


def read_back_matches(written: float, read: str, entry: ParamEntry) -> bool:
    """Whether the value the firmware reports (``read``, as cflib gives it: a string) is ``written`` as its type
    holds it (a float comes back rounded to the type's precision)."""
    try:
        got = float(read)
    except ValueError:
        return False
    fmt = FLOAT_FORMATS.get(entry.ctype)
    if fmt is None:
        return got == written
    held = struct.unpack(fmt, struct.pack(fmt, float(written)))[0]
    return got == held or math.isclose(got, held, rel_tol=1e-6, abs_tol=1e-12)


def protocol_notes(drone_id: str, protocol: int) -> list[str]:
    """What a firmware speaking CRTP ``protocol`` cannot do as the newest does (said once, at connect)."""
    if protocol >= SUPERVISOR_PROTOCOL:
        return []
    return [f"{drone_id}: firmware speaks CRTP protocol {protocol} (the supervisor's commands want "
            f"{SUPERVISOR_PROTOCOL}): arming and emergency stop go the older way, supervisor state comes from its "
            "supervisor.info log variable"]


def grouped_lines(source: str, problems: Iterable[FirmwareProblem]) -> list[str]:
    """One line per (parameter, place, reason), naming every drone it applies to, prefixed by the fleet file:
    a misspelt name under ``all`` is one line for the whole fleet, not one per drone."""
    drones: dict[tuple[str, str, str], list[str]] = {}
    for p in problems:
        drones.setdefault((p.subject, p.where, p.why), []).append(p.drone_id)
    return [f"{source}: {where}: {', '.join(ids)}: {why}" for (_, where, why), ids in drones.items()]
