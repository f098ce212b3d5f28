"""The codec: round trips, and every kind of bad payload rejected with DecodeError."""

from __future__ import annotations

import math
from unittest import mock

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared import messages as m


def pose(**overrides: object) -> dict:
    body = {"v": m.SCHEMA_VERSION, "stamp_ns": 1, "seq": 2, "position": [1.0, 2.0, 3.0],
            "orientation": [0.0, 0.0, 0.0, 1.0]}
    body.update(overrides)
    return body


def test_round_trip_every_type_keeps_fields() -> None:
    msg = m.LeaderState(stamp_ns=123, seq=4, position=(1.0, -2.0, 1.0), velocity=(0.4, 0.0, 0.0),
                        phase="running", progress=0.5)
    assert m.decode(m.LeaderState, m.encode(msg)) == msg
    truth = m.SimTruth(stamp_ns=1, seq=0, ids=("cf1", "cf2"), positions=((0.0, 0.0, 1.0), (1.0, 1.0, 1.0)),
                       velocities=((0.0, 0.0, 0.0), (0.1, 0.0, 0.0)))
    assert m.decode(m.SimTruth, m.encode(truth)) == truth
    cmd = m.Command(stamp_ns=5, seq=1, command="land", drones=("cf3",))
    assert m.decode(m.Command, m.encode(cmd)).drones == ("cf3",)


def test_integers_decode_as_floats_for_float_fields() -> None:
    decoded = m.decode(m.Pose, msgpack.packb(pose(position=[1, 2, 3])))
    assert decoded.position == (1.0, 2.0, 3.0)
    assert all(isinstance(x, float) for x in decoded.position)


@pytest.mark.parametrize(("payload", "problem"), [
    (b"\xc1\xc1\xc1", "not msgpack"),
    (b"", "not msgpack"),
    (msgpack.packb([1, 2, 3]), "expected a map"),
    (msgpack.packb(pose(v=99)), "schema version"),
    (msgpack.packb({k: v for k, v in pose().items() if k != "position"}), "missing field 'position'"),
    (msgpack.packb(pose(position=[1.0, 2.0])), "expected 3 numbers"),
    (msgpack.packb(pose(position=["a", 2.0, 3.0])), "expected a number"),
    (msgpack.packb(pose(position=[True, 2.0, 3.0])), "expected a number"),
    (msgpack.packb(pose(position=[math.nan, 0.0, 0.0])), "not finite"),
    (msgpack.packb(pose(position=[math.inf, 0.0, 0.0])), "not finite"),
    (msgpack.packb(pose(position=[1e9, 0.0, 0.0])), "exceeds"),
    (msgpack.packb(pose(stamp_ns=-1)), "stamp_ns"),
    (msgpack.packb(pose(seq=1.5)), "seq"),
    (msgpack.packb(pose(orientation=[0, 0, 0, 5])), "exceeds"),
])
def test_bad_payloads_are_rejected(payload: bytes, problem: str) -> None:
    with pytest.raises(m.DecodeError, match=problem):
        m.decode(m.Pose, payload)


def test_enum_and_string_fields_are_checked() -> None:
    body = {"v": 1, "stamp_ns": 0, "seq": 0, "command": "selfdestruct", "drones": []}
    with pytest.raises(m.DecodeError, match="not one of"):
        m.decode(m.Command, msgpack.packb(body))
    body["command"], body["drones"] = "land", [7]
    with pytest.raises(m.DecodeError, match="expected a string"):
        m.decode(m.Command, msgpack.packb(body))
    body["drones"] = ["x" * 1000]
    with pytest.raises(m.DecodeError, match="longer than"):
        m.decode(m.Command, msgpack.packb(body))


def test_sim_truth_lengths_must_agree() -> None:
    body = {"v": 1, "stamp_ns": 0, "seq": 0, "ids": ["cf1", "cf2"], "positions": [[0, 0, 0]],
            "velocities": [[0, 0, 0]]}
    with pytest.raises(m.DecodeError, match="differ in length"):
        m.decode(m.SimTruth, msgpack.packb(body))


def test_json_schema_lists_every_field_with_its_unit() -> None:
    schema = m.json_schema(m.Setpoint)
    assert set(schema["required"]) == {"v", "stamp_ns", "seq", "position", "velocity", "yaw"}
    assert "[m, world]" in schema["properties"]["position"]["description"]
    assert m.json_schema(m.DroneStatus)["properties"]["state"]["enum"] == list(m.DRONE_STATES)


def test_an_oversized_payload_is_refused_before_it_is_unpacked() -> None:
    """Finding 3: a valid Setpoint padded with a 50 MB array was accepted (2 s, 836 MB peak). Refused before
    unpacking, decoding allocates almost nothing; the memory peak shows it (a wall-time bound flaked on a busy
    machine: 43 ms against 10 ms, with a 2.7 kB peak)."""
    import tracemalloc

    body = {"v": 1, "stamp_ns": 0, "seq": 0, "position": [0.0, 0.0, 1.0], "velocity": [0.0, 0.0, 0.0], "yaw": 0.0,
            "padding": list(range(5_000_000))}
    payload = msgpack.packb(body)
    assert len(payload) > 20_000_000
    tracemalloc.start()
    with pytest.raises(m.OversizeError, match="more than the 1024"):
        m.decode(m.Setpoint, payload)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 100_000, peak  # unpacking the padding would take hundreds of MB


def test_unknown_fields_are_rejected() -> None:
    with pytest.raises(m.DecodeError, match="unknown field 'extra'"):
        m.decode(m.Pose, msgpack.packb(pose(extra=1)))


def test_msgpack_limits_bound_what_is_inside_a_payload_under_the_size_limit() -> None:
    nested = b"\x91" * 900 + b"\x90"  # 900 nested one-element arrays: under 1 KB, deep
    with pytest.raises(m.DecodeError):
        m.decode(m.Pose, nested)
    many_keys = msgpack.packb({str(k): 0 for k in range(100)})
    with pytest.raises(m.DecodeError, match="not msgpack"):
        m.decode(m.Pose, many_keys)
    with pytest.raises(m.DecodeError, match="not msgpack"):
        m.decode(m.Pose, msgpack.packb(pose(position=b"\x00" * 10)))  # binary is never a field


@pytest.mark.parametrize("cls", m.ALL_TYPES)
def test_every_type_s_largest_valid_message_fits_its_byte_limit(cls: type[m.Message]) -> None:
    """The limits refuse only what no valid message can be: the biggest valid one of each type fits."""
    import dataclasses

    big: dict = {}
    for f in dataclasses.fields(cls):
        kind = f.metadata["kind"]
        big[f.name] = {
            "uint": m.MAX_INT, "float": -1e300 if f.metadata["limit"] is None else -f.metadata["limit"],
            "vec3": (-f.metadata["limit"] or 1.0,) * 3 if f.metadata["limit"] else (-1e300,) * 3,
            "quat": (-1.0,) * 4, "str": "é" * m.MAX_STRING,
            "enum": max(f.metadata["choices"] or ("",), key=len),
        }.get(kind)
    # the most drones a scenario has; path preview points; measured input topics
    count = {m.LeaderPath: 400, m.ServiceStatus: m.MAX_INPUT_TOPICS}.get(cls, 500)
    for f in dataclasses.fields(cls):
        if f.metadata["kind"] == "str_list":
            big[f.name] = tuple(str(i).rjust(64, "c") for i in range(count))  # distinct ids
        elif f.metadata["kind"] == "vec3_list":
            big[f.name] = tuple((-f.metadata["limit"] * 0.999,) * 3 for _ in range(count))
        elif f.metadata["kind"] == "float_list":
            big[f.name] = (-f.metadata["limit"],) * count
        elif f.metadata["kind"] == "enum_list":
            big[f.name] = (max(f.metadata["choices"], key=len),) * count
        elif f.metadata["kind"] == "quat_list":
            big[f.name] = ((-1.0,) * 4,) * count
        elif f.metadata["kind"] == "uint_list":
            big[f.name] = (m.MAX_INT,) * count
        elif f.metadata["kind"] in m.ROW_WIDTHS:
            width = m.ROW_WIDTHS[f.metadata["kind"]]
            big[f.name] = np.full((count, width) if width > 1 else count, -f.metadata["limit"] * 0.999)
    if cls is m.Command:
        big["command"] = "takeoff"
    msg = cls(**big)
    assert len(m.encode(msg)) <= cls.MAX_BYTES, (cls.TYPE, len(m.encode(msg)))
    assert m.decode(cls, m.encode(msg)) == msg


_ITEMS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.integers(-3000, 3000),
                   st.booleans(), st.text(max_size=3), st.none())


@settings(max_examples=300, deadline=None)
@given(rows=st.lists(st.lists(_ITEMS, min_size=2, max_size=5), max_size=6),
       ids=st.lists(st.one_of(st.text(max_size=300), st.integers(-5, 5)), max_size=6))
def test_the_fast_list_check_agrees_with_the_item_by_item_one(rows: list, ids: list) -> None:
    """A list field (a frame's ids, and its positions as version 1 recordings carry them) is accepted by the
    C-speed check only when the item-by-item check would accept it too, and decodes to the same message;
    anything else gets the same error."""
    body = {"v": 1, "stamp_ns": 1, "seq": 2, "ids": ids, "positions": rows,
            "orientations": [[0.0, 0.0, 0.0, 1.0]] * len(rows)}
    payload = msgpack.packb(body)

    def outcome() -> object:
        try:
            return m.decode(m.MocapFrame, payload)
        except m.DecodeError as exc:
            return str(exc)

    fast = outcome()
    with mock.patch.object(m, "_FAST_LIST_KINDS", frozenset()):
        slow = outcome()
    assert fast == slow


def _frame_v1(ids: list[str], positions: list[list[float]], orientations: list[list[float]]) -> bytes:
    """A frame as schema version 1 wrote it (rows as nested lists): what recordings made before hold."""
    return msgpack.packb({"v": 1, "stamp_ns": 5, "seq": 6, "ids": ids, "positions": positions,
                          "orientations": orientations})


def test_version_1_rows_as_lists_read_as_the_same_message_as_version_2_blocks() -> None:
    ids, positions, orientations = ["cf1", "cf2"], [[1.0, -2.0, 0.5], [3.25, 0.0, 1.0]], [[0.0, 0.0, 0.0, 1.0]] * 2
    old = m.decode(m.MocapFrame, _frame_v1(ids, positions, orientations))
    new = m.MocapFrame(stamp_ns=5, seq=6, ids=tuple(ids), positions=positions, orientations=orientations)
    assert old == new and m.decode(m.MocapFrame, m.encode(new)) == new
    assert msgpack.unpackb(m.encode(new))["v"] == m.SCHEMA_VERSION == 2
    assert type(msgpack.unpackb(m.encode(new))["positions"]) is bytes
    assert old.positions.shape == (2, 3) and old.orientations.shape == (2, 4)
    assert m.decode(m.MocapFrame, _frame_v1([], [], [])).positions.shape == (0, 3)


def test_a_message_owns_read_only_rows() -> None:
    source = np.array([[1.0, 2.0, 3.0]])
    batch = m.SetpointBatch(stamp_ns=1, seq=0, ids=("cf1",), positions=source, velocities=[(0.0, 0.0, 0.0)],
                            yaws=[0.0])
    source[0, 0] = 99.0  # the sender's array moves on; the message does not
    assert batch.positions[0, 0] == 1.0
    with pytest.raises(ValueError):
        batch.positions[0, 0] = 5.0
    decoded = m.decode(m.SetpointBatch, m.encode(batch))
    with pytest.raises(ValueError):
        decoded.velocities[0, 1] = 1.0
    assert decoded.setpoints() == [("cf1", m.Setpoint(stamp_ns=1, seq=0, position=(1.0, 2.0, 3.0),
                                                      velocity=(0.0, 0.0, 0.0), yaw=0.0))]


def _frame_v2(**fields: object) -> bytes:
    body = {"v": 2, "stamp_ns": 5, "seq": 6, "ids": ["cf1"], "positions": np.array([1.0, 2.0, 3.0]).tobytes(),
            "orientations": np.array([0.0, 0.0, 0.0, 1.0]).tobytes(), **fields}
    return msgpack.packb(body, use_bin_type=True)


@pytest.mark.parametrize(("fields", "says"), [
    ({"positions": np.array([1.0, 2.0]).tobytes()}, "not whole rows"),
    ({"positions": np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).tobytes()}, "differ in length"),
    ({"positions": np.array([1.0, np.nan, 3.0]).tobytes()}, "not finite"),
    ({"positions": np.array([1.0, np.inf, 3.0]).tobytes()}, "not finite"),
    ({"positions": np.array([1.0, 2e3, 3.0]).tobytes()}, "exceeds"),
    ({"orientations": np.array([0.0, 0.0, 0.0, 1.5]).tobytes()}, "exceeds"),
    ({"positions": [[1.0, 2.0, 3.0]]}, "expected a block of float64"),
    ({"positions": b""}, "differ in length"),
    ({"v": 1}, "expected a list"),  # version 1 never carried blocks
])
def test_a_bad_row_block_is_refused_and_named(fields: dict, says: str) -> None:
    with pytest.raises(m.DecodeError, match=says):
        m.decode(m.MocapFrame, _frame_v2(**fields))


def test_binary_is_refused_outside_the_row_blocks() -> None:
    body = msgpack.packb({"v": 2, "stamp_ns": 1, "seq": 0, "position": b"\0" * 24, "orientation": [0, 0, 0, 1]},
                         use_bin_type=True)
    with pytest.raises(m.DecodeError, match="not msgpack"):
        m.decode(m.Pose, body)


@settings(max_examples=200, deadline=None)
@given(rows=st.lists(st.tuples(*[st.floats(-1e3, 1e3, allow_subnormal=True)] * 3), max_size=60))
def test_row_blocks_carry_every_float_to_the_bit(rows: list[tuple[float, float, float]]) -> None:
    ids = tuple(f"cf{i}" for i in range(len(rows)))
    truth = m.SimTruth(stamp_ns=1, seq=0, ids=ids, positions=rows or np.empty((0, 3)),
                       velocities=np.zeros((len(rows), 3)))
    back = m.decode(m.SimTruth, m.encode(truth))
    assert back == truth
    assert np.array_equal(back.positions.view(np.int64), np.array(rows or np.empty((0, 3))).view(np.int64))
