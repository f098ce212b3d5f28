"""``--source motioncapture --type vicon|optitrack|qualisys|vrpn|mock --hostname H``: a real motion-capture
system through the ``motioncapture`` package (libmotioncapture).

The library is driven in a child process (:mod:`~services.mocap_bridge.motioncapture_child`, a plain
subprocess: no multiprocessing helper processes to outlive the service): with no server, ``vicon`` and
``optitrack`` block in ``connect`` holding the GIL (so a thread would freeze the whole service, signal
handlers included). The child connects, says so, and streams each frame's bodies down a pipe; the parent
stamps each frame on arrival (the systems' frames carry no timestamp) and keeps only the newest few. A child
that does not connect within ``CONNECT_TIMEOUT_S`` is killed, reaped, and the bridge exits with one line; one
that dies later (the system went away) is a :class:`SourceError` the node reports. The child is always
waited for.
"""

from __future__ import annotations

import collections
import select
import subprocess
import sys
import threading
from typing import Any

import msgpack
import numpy as np

from services.mocap_bridge.source import Frame, SourceError, SourceOptions
from shared.clock import wall_ns
from shared.scenario import MocapParams, Scenario

TYPES = ("vicon", "optitrack", "qualisys", "vrpn", "mock")
CONNECT_TIMEOUT_S = 5.0
"""How long a system may take to answer before the bridge gives up [s] (an unreachable one never does). A system on
the lab's network answers within a second; with the bridge's own start beside a busy machine's other work (up to
2 s here), an unreachable one is named within 10 s of the command."""
MAX_PENDING_FRAMES = 8
"""Frames kept between two reads of the node (older ones are dropped: only the newest pose matters)."""
POLL_S = 0.01
CHILD_EXIT_S = 2.0
"""How long a killed child may take to be reaped [s]."""
MAX_ITEM_BYTES = 4 * 1024 * 1024
"""Largest item the child may send (a frame of 10,000 bodies is about 1 MB)."""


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
        # a clean interpreter of its own (no Zenoh session, no threads copied), waited for when it ends
        self._child = subprocess.Popen([sys.executable, "-m", "services.mocap_bridge.motioncapture_child"],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        assert self._child.stdin is not None and self._child.stdout is not None
        self._out = self._child.stdout
        self._items = msgpack.Unpacker(self._out, max_buffer_size=MAX_ITEM_BYTES, use_list=True)
        try:
            self._child.stdin.write(msgpack.packb({"kind": kind, "options": config}))
            self._child.stdin.close()
        except BrokenPipeError:
            pass  # it died at once: reported as exiting while connecting
        self._frames: collections.deque[Frame] = collections.deque(maxlen=MAX_PENDING_FRAMES)
        self._lock = threading.Lock()
        self.error: str | None = None
        self.received = 0
        self._wait_connected(connect_timeout_s)
        self._reader = threading.Thread(target=self._read, name="motioncapture-reader", daemon=True)
        self._reader.start()

    def _recv(self) -> tuple[str, Any]:
        """The child's next item; EOFError once it has closed its end."""
        try:
            item = next(self._items)
        except StopIteration:
            raise EOFError from None
        except (ValueError, msgpack.UnpackException) as exc:
            raise EOFError(f"unreadable item from the driver ({type(exc).__name__})") from None
        if not (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str)):
            raise EOFError("unreadable item from the driver")
        return item[0], item[1]

    def _wait_connected(self, timeout_s: float) -> None:
        where = f"{self.kind} at {self.hostname!r}"
        ready, _, _ = select.select([self._out], [], [], timeout_s)
        if not ready:
            self._stop_child()
            raise SourceError(f"no answer from {where} within {timeout_s:.0f} s (is the system on and reachable?)")
        try:
            what, detail = self._recv()
        except EOFError:
            self._stop_child()
            raise SourceError(f"the motion-capture driver for {where} exited while connecting") from None
        if what != "connected":
            self._stop_child()
            raise SourceError(f"cannot connect to {where}: {detail}")

    def _read(self) -> None:
        while True:
            try:
                what, payload = self._recv()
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
        """Kill the child (a driver blocked in C++ ignores gentler signals) and reap it."""
        if self._child.poll() is None:
            self._child.kill()
        try:
            self._child.wait(timeout=CHILD_EXIT_S)
        except subprocess.TimeoutExpired:  # SIGKILL cannot be ignored: only an unkillable (D-state) child
            pass

    def close(self) -> None:
        self._stop_child()
        self._out.close()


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
                              options: SourceOptions) -> MotionCaptureSource:
    if not options.type:
        raise ValueError("--source motioncapture needs --type (" + ", ".join(TYPES) + ")")
    if options.type != "mock" and not options.hostname:
        raise ValueError(f"--type {options.type} needs --hostname (the motion-capture server)")
    settings: dict[str, Any] = parse_options(list(options.settings))
    return MotionCaptureSource(options.type, options.hostname or "", settings)
