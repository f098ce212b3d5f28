"""The child process that drives libmotioncapture for :mod:`~services.mocap_bridge.motioncapture_source`.

    python -m services.mocap_bridge.motioncapture_child   (its configuration as one msgpack map on stdin)

It connects, says so, and streams each frame's bodies to stdout as msgpack ``[what, payload]`` items:
``["connected", ""]``, then ``["frame", [names, [x, y, z, ...], [qx, qy, qz, qw, ...]]]`` per frame, or
``["error", text]`` once. It dies with its parent (``PR_SET_PDEATHSIG``): a driver blocked in C++ is never
left behind by a parent that was killed.
"""

from __future__ import annotations

import ctypes
import signal
import sys
from typing import BinaryIO

import msgpack

MAX_CONFIG_BYTES = 64 * 1024
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:  # not Linux: the parent's close() still kills and reaps it
        pass


def _send(out: BinaryIO, what: str, payload: object) -> None:
    out.write(msgpack.packb([what, payload]))
    out.flush()


def stream(kind: str, options: dict[str, str], out: BinaryIO) -> None:
    """Connect to ``kind`` with ``options``, then send every frame to ``out`` until the pipe closes."""
    try:
        import motioncapture

        mc = motioncapture.connect(kind, options)
    except Exception as exc:  # the library raises RuntimeError with the driver's message
        _send(out, "error", f"{type(exc).__name__}: {exc}")
        return
    _send(out, "connected", "")
    try:
        while True:
            mc.waitForNextFrame()
            names, positions, orientations = [], [], []
            for name, body in mc.rigidBodies.items():
                p, q = body.position, body.rotation
                names.append(str(name))
                positions += (float(p[0]), float(p[1]), float(p[2]))
                orientations += (float(q.x), float(q.y), float(q.z), float(q.w))
            _send(out, "frame", [names, positions, orientations])
    except (BrokenPipeError, KeyboardInterrupt):
        return
    except Exception as exc:
        _send(out, "error", f"{type(exc).__name__}: {exc}")


def main() -> int:
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C at the terminal is the parent's to handle
    config = msgpack.unpackb(sys.stdin.buffer.read(MAX_CONFIG_BYTES))
    try:
        stream(config["kind"], config["options"], sys.stdout.buffer)
    except BrokenPipeError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
