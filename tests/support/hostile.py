"""Hostile payloads for every topic of the contract, as Hypothesis strategies.

Each example is a key and a recipe ``make(now_ns) -> bytes`` (stamps are relative to the moment the
payload is sent). Every recipe yields something no receiver may act on: malformed bytes, a truncated
message, a field of the wrong type or out of range (NaN, inf, 1e300, 2^64-1, null, a map, binary),
another schema version, a field missing or unknown, an oversized body, or a valid message whose stamp is
far too old or far in the future. (A valid, fresh, forged message is an authentication problem, issue 11.)
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable
from typing import Any

import msgpack
from hypothesis import strategies as st

from shared import messages as m

DRONES = ("cf1", "cf2", "cf3", "cf4")
INVALID_VALUES = (math.nan, math.inf, -math.inf, 1e300, 2**64 - 1, None, {}, b"\x00", [[[]]])
"""Values that are invalid for every field kind."""
STALE_OFFSETS_S = (-3600.0, -10.0, -2.5, 10.0, 3600.0)
Recipe = Callable[[int], bytes]


def topics(ns: str, obstacle_names: tuple[str, ...]) -> list[tuple[str, type[m.Message] | None]]:
    """Every key the services subscribe to, with its type; plus an unknown drone and an unknown key."""
    keys: list[tuple[str, type[m.Message] | None]] = [
        (f"{ns}/leader/state", m.LeaderState), (f"{ns}/leader/path", m.LeaderPath), (f"{ns}/cmd", m.Command),
        (f"{ns}/sim/truth", m.SimTruth), (f"{ns}/drone/ghost/pose", m.Pose), (f"{ns}/unknown/thing", None),
        (f"{ns}/mocap/main/status", m.MocapStatus), (f"{ns}/mocap/main/frame", m.MocapFrame),
        (f"{ns}/follower/main/setpoints", m.SetpointBatch)]
    for d in DRONES:
        keys += [(f"{ns}/drone/{d}/pose", m.Pose), (f"{ns}/drone/{d}/setpoint", m.Setpoint),
                 (f"{ns}/drone/{d}/status", m.DroneStatus), (f"{ns}/drone/{d}/link", m.Link)]
    keys += [(f"{ns}/obstacle/{o}/pose", m.ObstaclePose) for o in obstacle_names]
    return keys


def template(cls: type[m.Message], now_ns: int) -> dict[str, Any]:
    """A valid wire map of ``cls`` stamped ``now_ns``."""
    example = {"uint": 0, "float": 0.5, "vec3": (0.0, 0.0, 1.0), "quat": (0.0, 0.0, 0.0, 1.0), "str": "x",
               "str_list": ("cf1",), "vec3_list": ((0.0, 0.0, 1.0),), "float_list": (100.0,), "uint_list": (1,),
               "quat_list": ((0.0, 0.0, 0.0, 1.0),), "vec3_rows": struct.pack("<3d", 0.0, 0.0, 1.0),
               "quat_rows": struct.pack("<4d", 0.0, 0.0, 0.0, 1.0), "float_rows": struct.pack("<d", 0.0)}
    body: dict[str, Any] = {"v": m.SCHEMA_VERSION}
    for f in dataclasses.fields(cls):
        kind = f.metadata["kind"]
        body[f.name] = (f.metadata["choices"][0] if kind == "enum" else (f.metadata["choices"][0],)
                        if kind == "enum_list" else example[kind])
    body["stamp_ns"] = now_ns
    return body


def _pack(body: dict[str, Any]) -> bytes:
    return msgpack.packb(body, use_bin_type=True)


@st.composite
def hostile_payload(draw: st.DrawFn, cls: type[m.Message] | None) -> tuple[str, Recipe]:
    """``(kind, recipe)``: what is wrong with the payload, and how to make it at a given time."""
    if cls is None:
        data = draw(st.binary(max_size=200))
        return "unknown key", lambda now: data
    names = [f.name for f in dataclasses.fields(cls)]
    kind = draw(st.sampled_from(["garbage", "truncated", "bad value", "version", "missing", "unknown field",
                                 "oversized", "stale stamp"]))
    if kind == "garbage":
        data = draw(st.binary(max_size=300))
        return kind, lambda now: data
    if kind == "truncated":
        cut = draw(st.floats(0.0, 0.999))
        return kind, lambda now: (lambda b: b[:int(len(b) * cut)])(_pack(template(cls, now)))
    if kind == "bad value":
        field, value = draw(st.sampled_from(names)), draw(st.sampled_from(INVALID_VALUES))
        return kind, lambda now: _pack({**template(cls, now), field: value})
    if kind == "version":
        version = draw(st.sampled_from([0, m.SCHEMA_VERSION + 1, 255, "1", None, 1.5, True]))
        return kind, lambda now: _pack({**template(cls, now), "v": version})
    if kind == "missing":
        field = draw(st.sampled_from(names))
        return kind, lambda now: _pack({k: v for k, v in template(cls, now).items() if k != field})
    if kind == "unknown field":
        return kind, lambda now: _pack({**template(cls, now), "extra": 1})
    if kind == "oversized":
        size = draw(st.integers(cls.MAX_BYTES + 1, 4 * 1024 * 1024))
        return kind, lambda now: _pack({**template(cls, now), "pad": b"\0" * size})
    offset_s = draw(st.sampled_from(STALE_OFFSETS_S))
    far = draw(st.booleans())
    return kind, lambda now: _pack(template(cls, 2**63 - 1 if far and offset_s > 0 else
                                            max(0, now + int(offset_s * 1e9))))


@st.composite
def hostile_message(draw: st.DrawFn, ns: str = "swarm", obstacle_names: tuple[str, ...] = ()) -> tuple[str, str,
                                                                                                       Recipe]:
    """``(key, kind, recipe)`` for any topic."""
    key, cls = draw(st.sampled_from(topics(ns, obstacle_names)))
    kind, recipe = draw(hostile_payload(cls))
    return key, kind, recipe
