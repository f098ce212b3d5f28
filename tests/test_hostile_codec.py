"""Property: no hostile payload on any topic decodes into something a service would act on."""

from __future__ import annotations

import time

import pytest
from hypothesis import HealthCheck, given, settings

from shared import messages as m
from shared.freshness import FreshnessRule
from shared.keys import Keys
from tests.support.hostile import hostile_message

KEYS = Keys("swarm")


@settings(max_examples=600, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(hostile_message(obstacle_names=("gate_left",)))
def test_every_hostile_payload_is_refused_with_a_decode_error_or_a_stamp_problem(example) -> None:
    key, kind, recipe = example
    now = time.time_ns()
    payload = recipe(now)
    cls = KEYS.message_type(key)
    if cls is None:
        return  # no service reads it, the recorder does not record it
    try:
        msg = m.decode(cls, payload)
    except m.DecodeError:
        return
    except Exception as exc:  # anything else would crash a service
        pytest.fail(f"{kind} payload on {key} raised {type(exc).__name__}: {exc}")
    assert kind == "stale stamp", f"a {kind} payload on {key} decoded: {msg}"
    assert FreshnessRule(max_age_s=2.0).problem(msg.stamp_ns, now) is not None
