"""Who may say what on the bus: the routers' access rules, by role (a certificate's common name).

Default deny. Every authenticated role may subscribe, read status and presence; beyond that a role may
publish only its own topics:

* mocap bridge: drone poses (per drone and as frames), obstacle poses, its mocap status;
* followers: setpoints (per drone, or a batch per follower process) and links;
* radio bridge: drone statuses and the simulator's truth;
* planner: the leader's state and path;
* dashboard and operator: mission commands (``{ns}/cmd``);
* ROS 2 bridge: nothing of the swarm's; mission commands only in a lab made with ``secure init --ros2-commands``
  (DDS authenticates no caller: whoever reaches the lab's DDS could then command the swarm);
* each role declares only its own liveliness token and status queryable (no role can pose as another).

Setpoints reach only the radio bridge, the dashboard (which records them) and the ROS 2 bridge (which shows
them); the other roles never receive one. Routers trust each other (common name ``swarmpath-router``): each
enforces the rules on the clients connected to it, so a message is checked where it enters the bus.
"""

from __future__ import annotations

from collections.abc import Callable

from shared.keys import COMMAND, SETPOINT_READERS, TOPICS, Keys

ROLES = ("router", "planner", "follower", "mocap", "radio", "dashboard", "operator", "ros2")
SERVICE_ROLES = tuple(r for r in ROLES if r != "router")
PUBLISHES: dict[str, tuple[str, ...]] = {role: tuple(t.pattern for t in TOPICS if role in t.publishers)
                                         for role in SERVICE_ROLES}
"""What each role may publish: the topic table's publishers."""
READABLE = tuple(t.pattern for t in TOPICS if t.readers is None)
"""What every role may receive: every topic but those only some roles read (setpoints); and presence and
statuses (liveliness tokens, status queryables)."""
RESTRICTED = {t.pattern: t.readers for t in TOPICS if t.readers is not None}
assert set(RESTRICTED.values()) == {SETPOINT_READERS}, "one restricted set of readers: one 'receive setpoints' rule"
CONTROL = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query")
ROS2_COMMANDS_RULE = "ros2 commands"
"""The rule a lab made with ``--ros2-commands`` adds: the ROS 2 bridge may publish mission commands."""


def access_control(keys: Keys, common_name: Callable[[str], str], ros2_commands: bool = False) -> dict:
    """The routers' ``access_control`` section for namespace ``keys.ns``; ``ros2_commands``: the ROS 2 bridge may
    send mission commands too."""
    rules = [
        {"id": "routers", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                      "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
         "key_exprs": [keys.all, "@/**"]},
        {"id": "observe", "permission": "allow", "flows": ["ingress"], "messages": list(CONTROL),
         "key_exprs": [keys.all]},
        {"id": "receive", "permission": "allow", "flows": ["egress"], "messages": ["put", "reply", "liveliness_token"],
         "key_exprs": [keys.every(t) for t in TOPICS if t.readers is None] + [keys.alive_all, keys.svc_all]},
        {"id": "learn interest", "permission": "allow", "flows": ["egress"],  # who listens (a publisher needs
         "messages": [*CONTROL, "declare_queryable"], "key_exprs": [keys.all]},  # it to send), never what
        {"id": "receive setpoints", "permission": "allow", "flows": ["egress"], "messages": ["put"],
         "key_exprs": [keys.every(t) for t in TOPICS if t.readers is not None]},
    ]
    subjects = [{"id": role, "cert_common_names": [common_name(role)]} for role in ROLES]
    policies = [{"rules": ["routers"], "subjects": ["router"]}]
    for role in SERVICE_ROLES:
        own = f"own {role}"  # a role's processes are the service of that name: {ns}/alive/{role}/{instance}
        rules.append({"id": own, "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "declare_queryable", "reply", "liveliness_token"],
                      "key_exprs": [keys.every(t) for t in TOPICS if role in t.publishers]
                      + [keys.alive(role, "*"), keys.svc_status(role, "*")]})
        allowed = ["observe", "receive", "learn interest", own] + (["receive setpoints"] if role in SETPOINT_READERS
                                                                   else [])
        if role == "ros2" and ros2_commands:
            rules.append({"id": ROS2_COMMANDS_RULE, "permission": "allow", "flows": ["ingress"], "messages": ["put"],
                          "key_exprs": [keys.every(COMMAND)]})
            allowed.append(ROS2_COMMANDS_RULE)
        policies.append({"rules": allowed, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def grants_ros2_commands(router_config: dict) -> bool:
    """Whether a router's configuration lets the ROS 2 bridge send mission commands."""
    rules = router_config.get("access_control", {}).get("rules", [])
    return any(rule.get("id") == ROS2_COMMANDS_RULE for rule in rules)
