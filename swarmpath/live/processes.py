"""Child processes of ``swarmpath run``: started, watched, and always stopped.

Children get ``PR_SET_PDEATHSIG`` (SIGTERM) so that even a SIGKILLed ``run`` leaves none
behind; ``stop`` sends SIGTERM, waits, then SIGKILLs stragglers.

Each child runs in a session of its own, as systemd gives each service a group of its own: with the kernel's
autogroups, a session is a scheduling group, so a service's share of the CPU does not shrink with whatever
else runs in the session that started ``run`` (the dashboard beside a busy terminal; docs/speed.md). A
Ctrl-C at the terminal thus reaches ``run`` alone, which stops its children in order (the radio bridge first,
landing what is up; the recorder after it) instead of every child at once.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

log = logging.getLogger("swarmpath.live.run")

_PR_SET_PDEATHSIG = 1
try:
    _libc: ctypes.CDLL | None = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:  # not Linux: rely on ProcessGroup.stop alone
    _libc = None


def _die_with_parent() -> None:
    if _libc is not None:
        _libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


LAST_LINES = 5
"""How many of a child's last lines a failure quotes."""


@dataclass
class Child:
    """A started process and the name we report it by."""

    name: str
    proc: subprocess.Popen[str]
    ready_prefix: str | None = None
    ready: threading.Event = field(default_factory=threading.Event)
    reader: threading.Thread | None = None
    """Forwards the child's lines; ends when the child (and anything holding its pipe) has exited."""
    last_lines: deque[str] = field(default_factory=lambda: deque(maxlen=LAST_LINES))
    """Its last lines, for a failure to quote (its lines may go where the reader of that failure is not)."""


READER_DRAIN_S = 1.0
"""How long ``stop`` waits for a stopped child's last lines [s] (a grandchild holding its pipe open would
otherwise keep us waiting)."""
LineSink = Callable[[str, str], None]
"""Takes (child name, one line it printed, newline included)."""


def to_stderr(_name: str, line: str) -> None:
    sys.stderr.write(line)


class ProcessGroup:
    """Processes started by one ``run``; every line they print (stdout and stderr) goes to ``on_line``
    (default: our stderr)."""

    def __init__(self, on_line: LineSink = to_stderr) -> None:
        self.children: list[Child] = []
        self.on_line = on_line

    def start(self, name: str, argv: list[str], ready_prefix: str | None = None,
              env: dict[str, str] | None = None) -> Child:
        """Start ``argv`` (with ``env`` added to our environment); its stdout and stderr go line by line to
        ``on_line``. If ``ready_prefix`` is given, ``child.ready`` is set when the child prints a line starting
        with it."""
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, errors="replace", preexec_fn=_die_with_parent, start_new_session=True,
                                env={**os.environ, **env} if env else None)
        child = Child(name, proc, ready_prefix)
        child.reader = threading.Thread(target=self._forward, args=(child,), name=f"lines-{name}", daemon=True)
        child.reader.start()
        self.children.append(child)
        return child

    def _forward(self, child: Child) -> None:
        assert child.proc.stdout is not None
        for line in child.proc.stdout:
            if child.ready_prefix and line.startswith(child.ready_prefix):
                child.ready.set()
            child.last_lines.append(line.rstrip())
            self.on_line(child.name, line)

    def wait_ready_line(self, child: Child, timeout_s: float) -> None:
        """Wait for ``child``'s ready line; raise if it exits first or the time runs out."""
        deadline = time.monotonic() + timeout_s
        while not child.ready.wait(0.05):
            if child.proc.poll() is not None:
                if child.reader is not None:
                    child.reader.join(READER_DRAIN_S)
                said = " | ".join(child.last_lines) or "nothing"
                raise RuntimeError(f"{child.name} exited with code {child.proc.returncode} before it was ready; "
                                   f"its last lines: {said}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"{child.name} did not become ready within {timeout_s:.0f} s")

    def dead(self) -> list[tuple[str, int]]:
        """Children that have exited, with their exit codes."""
        return [(c.name, c.proc.returncode) for c in self.children if c.proc.poll() is not None]

    def stop(self, names: set[str] | None = None, timeout_s: float = 3.0) -> dict[str, int]:
        """SIGTERM the named children (all if None), wait, SIGKILL stragglers; their exit codes."""
        chosen = [c for c in self.children if names is None or c.name in names]
        for c in chosen:
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        codes: dict[str, int] = {}
        for c in chosen:
            try:
                codes[c.name] = c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.0f s; killing it", c.name, timeout_s)
                c.proc.kill()
                codes[c.name] = c.proc.wait()
        for c in chosen:  # its last lines (a traceback, say) are forwarded before we go on
            if c.reader is not None:
                c.reader.join(timeout=READER_DRAIN_S)
        return codes
