"""Zenoh wiring of the dashboard: every sample under ``{ns}/**`` into the state and the recording;
HTTP commands out on ``{ns}/cmd``."""

from __future__ import annotations

import collections
import itertools
import threading
import time
from pathlib import Path

import uvicorn
import zenoh

from services.dashboard.app import create_app
from services.dashboard.recordings import RecordingError, Recordings
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState, scenario_view
from shared import messages as m
from shared.clock import wall_ns
from shared.mcap_reader import scenario_metadata
from shared.runtime import ServiceContext
from shared.zenoh_config import MAX_MESSAGE_BYTES

MAX_BACKLOG = 500_000
MAX_BACKLOG_BYTES = 256 * 1024 * 1024
"""Most payload bytes waiting for the ingest thread; past it (or ``MAX_BACKLOG`` samples) new ones are dropped."""
WAIT_S = 0.1
INGEST_PERIOD_S = 0.02
"""The ingest thread takes what has arrived at most this often [s]: at 50 drones some 400 samples a second
arrive one by one; waking for each cost more than decoding it. Adds at most this much to the ages shown."""
WS_MAX_MESSAGE_BYTES = 4096
"""Longest message a live client may send (it only ever says "next")."""
SERVER_START_TIMEOUT_S = 10.0
RECORDER_STOP_S = 10.0
"""How long stopping waits for the recorder thread's last write [s] (a slow disk's; then the rest is written
from the stopping thread)."""


class SampleQueue:
    """Every sample with its receipt time, fed by a Zenoh callback, drained by the ingest thread."""

    def __init__(self) -> None:
        self._items: collections.deque[tuple[str, bytes, int]] = collections.deque()
        self._lock = threading.Lock()
        self._bytes = 0
        self.arrived = threading.Event()
        self.dropped = 0
        self.oversize = 0

    def put(self, sample: zenoh.Sample) -> None:
        size = len(sample.payload)
        if size > MAX_MESSAGE_BYTES:  # no contract message is this long: refused before it is copied
            self.oversize += 1
            return
        self._append(str(sample.key_expr), sample.payload.to_bytes())

    def put_local(self, key: str, payload: bytes, recv_ns: int | None = None) -> None:
        """A record made here (a service's presence, or a sample passed on with its receipt time [ns, wall])
        queued beside the bus's samples, in receipt order."""
        self._append(key, payload, recv_ns)

    def _append(self, key: str, payload: bytes, recv_ns: int | None = None) -> None:
        item = (key, payload, wall_ns() if recv_ns is None else recv_ns)
        with self._lock:
            if len(self._items) >= MAX_BACKLOG or self._bytes + len(payload) > MAX_BACKLOG_BYTES:
                self.dropped += 1
                return
            self._bytes += len(payload)
            self._items.append(item)
        self.arrived.set()

    def drain(self) -> list[tuple[str, bytes, int]]:
        with self._lock:
            self.arrived.clear()
            items = list(self._items)
            self._items.clear()
            self._bytes = 0
        return items


class DashboardNode:
    """Serves HTTP on a thread of its own; ready (token declared) only once it listens."""

    def __init__(self, ctx: ServiceContext, settings: DashboardSettings) -> None:
        self.ctx, self.settings = ctx, settings
        self.state = SwarmState(ctx.keys, ctx.scenario.drone_ids if ctx.scenario else None,
                                1.0 / settings.update_hz,
                                [o.name for o in ctx.scenario.obstacles] if ctx.scenario else ())
        metadata = scenario_metadata(ctx.scenario.source, ctx.keys.ns) if ctx.scenario else {}
        self.recordings = Recordings(settings.record_dir, ctx.keys, settings.flush_period_s, settings.rotate_bytes,
                                     metadata, settings.storage)
        self.samples = SampleQueue()
        self.to_record = SampleQueue()
        """Valid samples on their way to the recorder thread: a slow disk holds back the recording only, never
        what the page shows (a build beside a flight once kept the page's poses 0.5 s old)."""
        self._recorder_stop = threading.Event()
        self._cmd_lock = threading.Lock()
        self._cmd_seq = 0
        self._presence_seq = itertools.count()
        self.cmd_out = ctx.track(ctx.session.declare_publisher(ctx.keys.cmd))
        ctx.track(ctx.session.declare_subscriber(ctx.keys.all, self.samples.put))
        ctx.track(ctx.session.liveliness().declare_subscriber(ctx.keys.alive_all, self._on_alive, history=True))
        if settings.record_path or settings.record_now:
            try:
                self.recordings.start(settings.record_path)
            except RecordingError as exc:  # serve and command anyway: the page and /api/health say why
                self.recordings.error = str(exc)
                ctx.log.error("%s; serving without a recording", exc)
        app = create_app(self.state, settings, self.recordings, self.send_command,
                         scenario_view(ctx.scenario) if ctx.scenario else None)
        config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="warning", access_log=False,
                                ws="websockets-sansio", ws_max_size=WS_MAX_MESSAGE_BYTES)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="dashboard-http", daemon=True)
        self.thread.start()
        self.recorder = threading.Thread(target=self._record, name="dashboard-recorder", daemon=True)
        self.recorder.start()
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                self._stop_recorder()
                raise ValueError(f"cannot serve HTTP on {settings.host}:{settings.port}")
            time.sleep(0.01)
        # a token from --token or $SWARMPATH_TOKEN is the operator's secret: never written to a log
        shown = f"control token {settings.token}" if settings.token_generated else "control token as given"
        ctx.log.info("dashboard at http://%s:%d (%s)", settings.host, settings.port, shown)
        if self.recordings.current:
            ctx.log.info("recording to %s", self.recordings.current.path)

    def send_command(self, command: str, drones: tuple[str, ...]) -> None:
        """Publish a mission command (called from HTTP handlers, never from a Zenoh callback)."""
        with self._cmd_lock:
            msg = m.Command(stamp_ns=wall_ns(), seq=self._cmd_seq, command=command, drones=drones)
            self._cmd_seq += 1
            self.cmd_out.put(m.encode(msg))
        self.ctx.counters.msgs_out += 1
        self.ctx.log.info("command %s from the dashboard (%s)", command, ",".join(drones) or "all")

    def _on_alive(self, sample: zenoh.Sample) -> None:
        """A token came or went: shown now, and recorded (by the ingest thread, in order with the samples)."""
        key, alive = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
        self.state.set_alive(key, alive)
        parts = self.ctx.keys.alive_parts(key)
        if parts is None:
            return
        change = m.PresenceChange.APPEARED if alive else m.PresenceChange.VANISHED
        msg = m.ServicePresence(stamp_ns=wall_ns(), seq=next(self._presence_seq), service=parts[0],
                                instance=parts[1], change=change)
        self.samples.put_local(self.ctx.keys.presence(self.ctx.instance), m.encode(msg))

    def _ingest(self) -> None:
        for key, payload, recv_ns in self.samples.drain():
            self.ctx.counters.msgs_in += 1
            if self.state.ingest(key, payload, recv_ns):  # only valid contract messages are recorded
                self.to_record.put_local(key, payload, recv_ns)
        self.ctx.counters.bad_inputs = self.state.bad_inputs + self.samples.oversize
        self.recordings.dropped = self.samples.dropped + self.to_record.dropped

    def _write_recording(self) -> None:
        for key, payload, recv_ns in self.to_record.drain():
            self.recordings.write(key, payload, recv_ns)
        self.recordings.tick()

    def _record(self) -> None:
        """The recorder thread: what the ingest thread passed on, to the file, and the file flushed in time."""
        while not self._recorder_stop.is_set():
            self.to_record.arrived.wait(WAIT_S)
            self._write_recording()
            self._recorder_stop.wait(INGEST_PERIOD_S)

    def _stop_recorder(self) -> Path | None:
        """Stop the recorder thread, write what it had left and close the recording; returns its path."""
        self._recorder_stop.set()
        if self.recorder.is_alive():
            self.recorder.join(timeout=RECORDER_STOP_S)
        self._write_recording()
        return self.recordings.stop()

    def run(self) -> None:
        try:
            while not self.ctx.stop.is_set():
                self.samples.arrived.wait(WAIT_S)
                self._ingest()
                self.ctx.stop.wait(INGEST_PERIOD_S)  # what arrives meanwhile is taken in one go
        finally:
            self.server.should_exit = True
            self._ingest()
            closed = self._stop_recorder()
            if closed:
                self.ctx.log.info("recording closed: %s", closed)
            self.thread.join(timeout=2.0)
            if self.samples.dropped:
                self.ctx.log.warning("dropped %d samples: ingest fell behind", self.samples.dropped)
