"""Zenoh wiring of the dashboard: every sample under ``{ns}/**`` into the state and the recorder."""

from __future__ import annotations

import collections
import threading
import time

import uvicorn
import zenoh

from services.dashboard.app import create_app
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState
from shared.mcap_reader import scenario_metadata
from shared.mcap_writer import McapRecorder
from shared.runtime import ServiceContext

MAX_BACKLOG = 500_000
WAIT_S = 0.1
SERVER_START_TIMEOUT_S = 10.0


class SampleQueue:
    """Every sample with its receipt time, fed by a Zenoh callback, drained by the ingest thread."""

    def __init__(self) -> None:
        self._items: collections.deque[tuple[str, bytes, int]] = collections.deque()
        self._lock = threading.Lock()
        self.arrived = threading.Event()
        self.dropped = 0

    def put(self, sample: zenoh.Sample) -> None:
        item = (str(sample.key_expr), sample.payload.to_bytes(), time.time_ns())
        with self._lock:
            if len(self._items) >= MAX_BACKLOG:
                self.dropped += 1
                return
            self._items.append(item)
        self.arrived.set()

    def drain(self) -> list[tuple[str, bytes, int]]:
        with self._lock:
            self.arrived.clear()
            items = list(self._items)
            self._items.clear()
        return items


class DashboardNode:
    """Serves HTTP on a thread of its own; ready (token declared) only once it listens."""

    def __init__(self, ctx: ServiceContext, settings: DashboardSettings) -> None:
        self.ctx, self.settings = ctx, settings
        self.state = SwarmState(ctx.keys)
        metadata = scenario_metadata(ctx.scenario.source, ctx.keys.ns) if ctx.scenario else {}
        self.recorder = McapRecorder(settings.record_path, ctx.keys, settings.flush_period_s, metadata) \
            if settings.record_path else None
        self.samples = SampleQueue()
        ctx.track(ctx.session.declare_subscriber(ctx.keys.all, self.samples.put))
        ctx.track(ctx.session.liveliness().declare_subscriber(ctx.keys.alive_all, self._on_alive, history=True))
        app = create_app(self.state, self.recorder)
        config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="warning", access_log=False)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="dashboard-http", daemon=True)
        self.thread.start()
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                self._close_recorder()
                raise ValueError(f"cannot serve HTTP on {settings.host}:{settings.port}")
            time.sleep(0.01)
        ctx.log.info("dashboard at http://%s:%d", settings.host, settings.port)
        if self.recorder:
            ctx.log.info("recording to %s", self.recorder.path)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self.state.set_alive(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def _ingest(self) -> None:
        for key, payload, recv_ns in self.samples.drain():
            self.ctx.counters.msgs_in += 1
            if self.recorder:
                self.recorder.write(key, payload, recv_ns)
            self.state.ingest(key, payload, recv_ns)
        self.ctx.counters.bad_inputs = self.state.bad_inputs
        if self.recorder:
            self.recorder.maybe_flush()

    def _close_recorder(self) -> None:
        if self.recorder:
            self.recorder.close()
            self.ctx.log.info("recording closed: %s (%d messages)", self.recorder.path, self.recorder.messages)

    def run(self) -> None:
        try:
            while not self.ctx.stop.is_set():
                self.samples.arrived.wait(WAIT_S)
                self._ingest()
        finally:
            self.server.should_exit = True
            self._ingest()
            self._close_recorder()
            self.thread.join(timeout=2.0)
            if self.samples.dropped:
                self.ctx.log.warning("dropped %d samples: ingest fell behind", self.samples.dropped)
