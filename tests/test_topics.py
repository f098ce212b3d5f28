"""Issue 25: one topic table (shared/keys.py) from which keys, message types, the access rules, replay's
control set and every subscription come; no key expression written anywhere else."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from shared import keys as topics
from shared import messages as m
from shared.keys import SETPOINT_READERS, TOPICS, Keys
from swarmpath.analysis.replay import CONTROL_TOPICS
from swarmpath.secure.acl import PUBLISHES, READABLE, SERVICE_ROLES, access_control
from tests.conftest import ROOT

KEYS = Keys("lab/a")


@pytest.mark.parametrize("topic", TOPICS, ids=lambda t: t.pattern)
def test_each_topic_s_keys_carry_its_message_and_name(topic: topics.Topic) -> None:
    if "*" in topic.pattern:
        key = KEYS.of(topic, "cf7")
        assert KEYS.name_in(key) == "cf7" and key == f"lab/a/{topic.pattern.replace('*', 'cf7')}"
    else:
        key = KEYS.every(topic)
        with pytest.raises(ValueError):
            KEYS.name_in(key)
    assert KEYS.topic(key) is topic and KEYS.message_type(key) is topic.message


def test_keys_outside_the_table_have_no_topic() -> None:
    for key in ("lab/a/drone/cf1/bogus", "lab/a/drone/cf1/pose/x", "lab/b/drone/cf1/pose", "lab/a/alive/radio/main",
                "lab/a/svc/radio/main/status", "lab/a", "lab/a/leader"):
        assert KEYS.topic(key) is None and KEYS.message_type(key) is None, key
    with pytest.raises(ValueError):
        KEYS.name_in("lab/a/alive/radio/main")


def test_every_message_type_but_the_service_status_has_exactly_one_topic() -> None:
    carried = [t.message for t in TOPICS]
    assert sorted(c.TYPE for c in carried) == sorted(c.TYPE for c in m.ALL_TYPES if c is not m.ServiceStatus)


def test_the_access_rules_are_the_tables() -> None:
    for role in SERVICE_ROLES:
        assert set(PUBLISHES[role]) == {t.pattern for t in TOPICS if role in t.publishers}, role
    restricted = {t.pattern for t in TOPICS if t.readers is not None}
    assert restricted == {"drone/*/setpoint", "follower/*/setpoints"} and not restricted & set(READABLE)
    rules = {r["id"]: r for r in access_control(KEYS, lambda role: f"swarmpath-{role}")["rules"]}
    assert set(rules["receive setpoints"]["key_exprs"]) == {f"lab/a/{p}" for p in restricted}
    policies = access_control(KEYS, lambda role: role)["policies"]
    reading = {p["subjects"][0] for p in policies if "receive setpoints" in p["rules"]}
    assert reading == set(SETPOINT_READERS)


def test_replay_holds_back_the_control_topics_of_the_table() -> None:
    assert set(CONTROL_TOPICS) == {"{ns}/cmd", "{ns}/drone/*/setpoint", "{ns}/follower/*/setpoints"}


KEY_EXPRESSION = re.compile(r"""f["'][^"']*\{[a-z_.]*\bns\}/""")
"""An f-string that starts a key expression from a namespace: only shared/keys.py may write one."""


def test_no_key_expression_is_written_outside_the_table() -> None:
    found = []
    for path in [*ROOT.glob("services/**/*.py"), *ROOT.glob("swarmpath/**/*.py"), *ROOT.glob("shared/**/*.py")]:
        if path == ROOT / "shared" / "keys.py":
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if KEY_EXPRESSION.search(line) and "acl.py" not in path.name:
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
            if re.search(r"""split\(["']/["']\)\[-2\]""", line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()} (Keys.name_in)")
    assert found == []


def test_every_service_subscribes_through_the_table() -> None:
    direct = [f"{p.relative_to(ROOT)}" for p in Path(ROOT / "services").glob("**/*.py")
              if re.search(r"ctx\.subscribe_(latest|queued)\(", p.read_text())]
    assert direct == []


def test_the_architecture_doc_holds_the_table_the_code_uses() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text()
    shown = text.split("<!-- topics -->\n", 1)[1].split("\n<!-- /topics -->", 1)[0]
    assert shown == topics.topic_table(), "regenerate it: .venv/bin/python -m shared.keys"
