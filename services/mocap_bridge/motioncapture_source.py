"""``--source motioncapture --type vicon|optitrack|qualisys|vrpn|mock --hostname H``: a real motion-capture
system through the ``motioncapture`` package (libmotioncapture).

The library is driven in a child process: with no server, ``vicon`` and ``optitrack`` block in ``connect``
holding the GIL (so a thread would freeze the whole service, signal handlers included). The child
connects, says so, and streams each frame's bodies down a pipe; the parent stamps each frame on arrival
(the systems' frames carry no timestamp) and keeps only the newest few. A child that does not connect
within ``CONNECT_TIMEOUT_S`` is killed and the bridge exits with one line; one that dies later (the system
went away) is a :class:`SourceError` the node reports.
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import threading
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from services.mocap_bridge.source import Frame, SourceError
from shared.clock import wall_ns
from shared.scenario import MocapParams, Scenario

TYPES = ("vicon", "optitrack", "qualisys", "vrpn", "mock")
CONNECT_TIMEOUT_S = 8.0
"""How long a system may take to answer before the bridge gives up [s] (an unreachable one never does)."""
MAX_PENDING_FRAMES = 8
"""Frames kept between two reads of the node (older ones are dropped: only the newest pose matters)."""
POLL_S = 0.01


def _stream(kind: str, options: dict[str, str], conn: Connection) -> None:
    """Child process: connect, report, then send ``(names, [x, y, z, ...], [qx, qy, qz, qw, ...])`` per frame."""
    try:
        import motioncapture

        mc = motioncapture.connect(kind, options)
    except Exception as exc:  # the library raises RuntimeError with the driver's message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("connected", ""))
    try:
        while True:
            mc.waitForNextFrame()
            names, positions, orientations = [], [], []
            for name, body in mc.rigidBodies.items():
                p, q = body.position, body.rotation
                names.append(str(name))
                positions += (float(p[0]), float(p[1]), float(p[2]))
                orientations += (float(q.x), float(q.y), float(q.z), float(q.w))
            conn.send(("frame", (names, positions, orientations)))
    except (BrokenPipeError, EOFError, KeyboardInterrupt):
        return
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))


class MotionCaptureSource:
    """Frames of a motion-capture system's rigid bodies, stamped on arrival [ns, this host's clock]."""

    needs_truth = False

    def __init__(self, kind: str, hostname: str, options: dict[str, str] | None = None,
                 connect_timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        if kind not in TYPES:
            raise SourceError(f"unknown motion-capture type {kind!r} (known: {', '.join(TYPES)})")
        self.kind, self.hostname = kind, hostname
        self.name = kind
        config = {"hostname": hostname, **(options or {})}
        ctx = multiprocessing.get_context("spawn")  # a clean interpreter: no Zenoh session, no threads copied
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._child = ctx.Process(target=_stream, args=(kind, config, child_conn), daemon=True,
                                  name=f"motioncapture-{kind}")
        self._child.start()
        child_conn.close()
        self._frames: collections.deque[Frame] = collections.deque(maxlen=MAX_PENDING_FRAMES)
        self._lock = threading.Lock()
        self.error: str | None = None
        self.received = 0
        self._wait_connected(connect_timeout_s)
        self._reader = threading.Thread(target=self._read, name="motioncapture-reader", daemon=True)
        self._reader.start()

    def _wait_connected(self, timeout_s: float) -> None:
        where = f"{self.kind} at {self.hostname!r}"
        if not self._conn.poll(timeout_s):
            self._stop_child()
            raise SourceError(f"no answer from {where} within {timeout_s:.0f} s (is the system on and reachable?)")
        try:
            what, detail = self._conn.recv()
        except EOFError:
            self._stop_child()
            raise SourceError(f"the motion-capture driver for {where} exited while connecting") from None
        if what != "connected":
            self._stop_child()
            raise SourceError(f"cannot connect to {where}: {detail}")

    def _read(self) -> None:
        while True:
            try:
                what, payload = self._conn.recv()
            except (EOFError, OSError):
                self.error = self.error or f"lost the connection to {self.kind} at {self.hostname!r}"
                return
            if what == "error":
                self.error = f"{self.kind} at {self.hostname!r}: {payload}"
                return
            try:
                frame = Frame.of(wall_ns(), *payload)
            except (TypeError, ValueError) as exc:  # rows that do not match its names: the driver is broken
                self.error = f"{self.kind} at {self.hostname!r}: a frame the bridge cannot read ({exc})"
                return
            with self._lock:
                self._frames.append(frame)
                self.received += 1

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: np.ndarray) -> None:
        """Not a simulator: ground truth is not used."""

    def frames(self, now_ns: int) -> list[Frame]:
        with self._lock:
            out = list(self._frames)
            self._frames.clear()
        if not out and self.error is not None:
            raise SourceError(self.error)
        return out

    def wait_s(self, now_ns: int) -> float:
        return POLL_S

    def _stop_child(self) -> None:
        if self._child.is_alive():
            self._child.kill()  # a driver blocked in C++ ignores gentler signals
        self._child.join(timeout=2.0)

    def close(self) -> None:
        self._stop_child()
        self._conn.close()


def parse_options(items: list[str]) -> dict[str, str]:
    """``KEY=VALUE`` items (``--mocap-option``) as the library's configuration map."""
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--mocap-option {item!r}: expected KEY=VALUE")
        options[key] = value
    return options


def make_motioncapture_source(scenario: Scenario, drone_ids: list[str], effects: MocapParams,
                              args: argparse.Namespace) -> MotionCaptureSource:
    if not getattr(args, "type", None):
        raise ValueError("--source motioncapture needs --type (" + ", ".join(TYPES) + ")")
    if args.type != "mock" and not getattr(args, "hostname", None):
        raise ValueError(f"--type {args.type} needs --hostname (the motion-capture server)")
    options: dict[str, Any] = parse_options(getattr(args, "mocap_option", []) or [])
    return MotionCaptureSource(args.type, args.hostname or "", options)
