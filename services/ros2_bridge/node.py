"""Zenoh wiring of the ROS 2 bridge: the swarm's mocap frames, leader, setpoints, links and statuses in; the core's
records out to ROS 2 through a port (:class:`~services.ros2_bridge.rclpy_adapter.RclpyPort`); ROS 2's command
calls out on ``{ns}/cmd``, with ``--ros2-commands`` only.

Every input is decoded and validated as every service's is (a bad one is dropped and counted); mocap frames are
taken every one in order (one PoseArray a frame), the rest the latest per key (the leader's state too: ROS 2
shows where it is, not each phase change).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Protocol

from services.ros2_bridge.core import Out, Ros2BridgeCore
from services.ros2_bridge.mapping import POSES, STREAMS
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.presence import Presence
from shared.runtime import RateLoop, ServiceContext

RATE_HZ = 100.0
"""The bridge's loop: the mocap rate (frames are queued: every one goes out, within 10 ms of its arrival)."""
SPIN_EVERY = 5
"""ROS 2's command calls are served every this many loops (20 Hz: a person's call needs no more)."""


class RosPort(Protocol):
    """Where the records go (rclpy's DDS, or a test's list)."""

    def publish(self, out: Out) -> bool:
        """Send ``out``; False if nothing reads its topic (a stream is then not sent)."""

    def wants(self, pattern: str) -> bool:
        """Whether anything reads a topic of ``pattern`` (mapping.TOPICS) now."""

    def spin(self) -> None: ...

    def close(self) -> None: ...


PortFactory = Callable[[Callable[[str], str] | None], RosPort]
"""Makes the port, given the command callback (None: no command services)."""


class Ros2Node:
    """Feeds the core from the bus at ``RATE_HZ`` and hands what it returns to the port."""

    def __init__(self, ctx: ServiceContext, make_port: PortFactory, pose_rate_hz: float = 30.0,
                 commands: bool = False) -> None:
        assert ctx.scenario is not None
        self.ctx = ctx
        self.core = Ros2BridgeCore(ctx.scenario, pose_rate_hz)
        ctx.subscribe(topics.MOCAP_FRAME, keep="every")  # one PoseArray a frame: none may be skipped
        for topic in (topics.LEADER_PATH, topics.DRONE_STATUS, topics.DRONE_LINK, topics.SETPOINT_BATCH,
                      topics.DRONE_SETPOINT):
            ctx.subscribe(topic)
        # the leader's state is queued for those who act on each phase change; ROS 2 shows where it is now
        ctx.subscribe(topics.LEADER_STATE, keep="latest")
        self._presence_changed = threading.Event()
        self._presence_changed.set()  # the first tick takes whoever is there
        self.presence = Presence(ctx.session, ctx.keys.alive_all, on_change=self._presence_changed.set)
        self.command_out = ctx.outlet(ctx.keys.cmd) if commands else None
        self._commands: list[str] = []
        self._ticks = 0
        self.frames_in = 0
        self.pose_arrays_sent = 0
        self._lock = threading.Lock()
        self.port = make_port(self._on_command if commands else None)

    def _on_command(self, name: str) -> str:
        """A ROS 2 Trigger call (the port's thread): queued for the loop, which publishes it."""
        with self._lock:
            self._commands.append(name)
        return f"{name} sent to every drone"

    def _inputs(self) -> list[Out]:
        latest, queued = self.ctx.mailbox.take()
        self.core.read = frozenset(t for t in STREAMS if self.port.wants(t))  # a stream nobody reads is not built
        setpoints_read = "{id}/setpoint" in self.core.read
        out: list[Out] = []
        for key, payload in [*queued, *latest.items()]:  # the queued are mocap frames, each in order
            cls = self.ctx.keys.message_type(key)
            if cls is None or (cls in (m.SetpointBatch, m.Setpoint) and not setpoints_read):
                continue  # (50 drones' setpoints, 100 times a second, are not decoded for nobody)
            msg = self.ctx.decode(cls, payload, key)
            self.frames_in += isinstance(msg, m.MocapFrame)
            if msg is not None:
                out += self.core.take(msg, key, self.ctx.keys.drone_in(key))
        return out

    def _send_commands(self) -> None:
        with self._lock:
            names, self._commands = self._commands, []
        for name in names:
            assert self.command_out is not None
            self.command_out.publish(m.Command, wall_ns(), command=name, drones=())
            self.ctx.log.info("command %s all, from ROS 2", name)

    def tick(self, now_ns: int) -> None:
        out = self._inputs()
        if self._presence_changed.is_set():  # a token came or went (Zenoh's callback only sets the flag)
            self._presence_changed.clear()
            self.core.presence({f"{s}/{i}" for k in self.presence.alive()
                                if (parts := self.ctx.keys.alive_parts(k)) for s, i in [parts]})
        out += self.core.tick(now_ns)
        for record in out:
            sent = self.port.publish(record)
            self.ctx.counters.msgs_out += sent
            self.pose_arrays_sent += sent and record.topic == POSES
        self._ticks += 1
        if self._ticks % SPIN_EVERY == 0:
            self.port.spin()
            self._send_commands()

    def run(self) -> None:
        loop = RateLoop(RATE_HZ, self.ctx)
        try:
            while loop.sleep():
                self.tick(wall_ns())
        finally:
            self.ctx.log.info("%d mocap frames in, %d sent as PoseArrays (none while nobody subscribed)",
                              self.frames_in, self.pose_arrays_sent)
            self.presence.close()
            self.port.close()
