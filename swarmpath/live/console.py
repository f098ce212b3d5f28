"""What ``swarmpath run`` shows a person, and the log file that keeps everything else.

Every line of every service (and of ``run`` itself) goes to the run's log file, ``runs/<name>.log``
beside the recording. The terminal gets the dashboard's address, one progress line (kept up to date in
place when stderr is a terminal; else one plain line per phase change), every warning and error, and the
summary. ``--verbose`` shows every line as well, as the services print them.
"""

from __future__ import annotations

import logging
import re
import sys
import threading
import time
from pathlib import Path
from typing import IO, TextIO

from swarmpath.live.router import READY_LINE

LOG_LINE = re.compile(r"^\d{4}-\d\d-\d\d (\d\d:\d\d:\d\d),\d{3} (\S+) (DEBUG|INFO|WARNING|ERROR|CRITICAL) (.*)$")
"""A line in the format of ``shared.runtime.setup_logging``: time, logger, level, message."""
SHOWN_LEVELS = ("WARNING", "ERROR", "CRITICAL")
REDRAW_PERIOD_S = 0.25
"""The progress line on a terminal is redrawn at most this often [s] (a person reads no faster)."""
CLEAR_LINE = "\r\x1b[K"
LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


class RunConsole:
    """The terminal and the log file of one run. Thread-safe: services' lines arrive on reader threads."""

    def __init__(self, log_path: Path, verbose: bool = False, terminal: TextIO | None = None) -> None:
        self.log_path = log_path
        self.verbose = verbose
        self.terminal = terminal or sys.stderr
        self.in_place = self.terminal.isatty()
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] = open(log_path, "a", buffering=1, encoding="utf-8")  # noqa: SIM115 (closed by close())
        self._lock = threading.Lock()
        self._progress = ""
        self._drawn_s = 0.0
        self._phase = ""
        self.flight_over = False
        """Set as the radio bridge is told to stop: from then on the other services' warnings go to the log
        only (they are about shutting down: the simulator's poses end with the radio bridge); the radio
        bridge's own, about the drones it may still be landing, are still shown."""

    # --- lines of the services and of run itself -------------------------------------------------------

    def child_line(self, name: str, line: str) -> None:
        """One line a service printed: to the log; to the terminal if it is a warning or an error, or not a
        log line at all (a traceback, a one-line error), or with ``--verbose``."""
        line = line.rstrip("\n")
        with self._lock:
            if self._file.closed:  # a straggler's line after the run has ended: only its terminal is left
                self.terminal.write(f"{name}: {line}\n")
                return
            self._file.write(f"{name} | {line}\n")
            shown = self._shown(name, line)
            if shown is not None:
                self._print(shown)

    def _shown(self, name: str, line: str) -> str | None:
        if self.verbose:
            return line
        if not line.strip() or line.startswith(READY_LINE):
            return None
        parsed = LOG_LINE.match(line)
        if parsed is None:
            return f"{name}: {line}"
        clock, _logger, level, message = parsed.groups()
        if level not in SHOWN_LEVELS or (self.flight_over and name.split("/")[0] != "radio"):
            return None
        return f"{clock} {name} {level}: {message}"

    def log_handler(self, level: str) -> list[logging.Handler]:
        """Handlers for ``run``'s own logger: everything to the file, ``level`` and up (WARNING and up unless
        ``--verbose``) to the terminal."""
        to_file = logging.StreamHandler(self._file)
        to_file.setFormatter(logging.Formatter("run | " + LOG_FORMAT))
        to_terminal = _ConsoleHandler(self)
        to_terminal.setLevel(level if self.verbose else "WARNING")
        to_terminal.setFormatter(logging.Formatter(LOG_FORMAT if self.verbose else "%(levelname)s: %(message)s"))
        return [to_file, to_terminal]

    def say(self, text: str) -> None:
        """A line for the person (and the log)."""
        with self._lock:
            self._file.write(f"run | {text}\n")
            self._print(text)

    def _print(self, text: str) -> None:
        if self.in_place and self._progress:
            self.terminal.write(f"{CLEAR_LINE}{text}\n{self._progress}")
        else:
            self.terminal.write(f"{text}\n")
        self.terminal.flush()

    # --- the progress line ----------------------------------------------------------------------------

    def progress(self, phase: str, detail: str) -> None:
        """``phase`` and what is happening in it: redrawn in place on a terminal; else a line when the
        phase changes."""
        text = f"{phase}: {detail}" if detail else phase
        now = time.monotonic()
        with self._lock:
            changed = phase != self._phase
            self._phase = phase
            if self.in_place:
                if text != self._progress and (changed or now - self._drawn_s >= REDRAW_PERIOD_S):
                    self._progress, self._drawn_s = text, now
                    self.terminal.write(f"{CLEAR_LINE}{text}")
                    self.terminal.flush()
            elif changed:
                self.terminal.write(f"{text}\n")
                self.terminal.flush()
            if changed:
                self._file.write(f"run | {text}\n")

    def end_progress(self) -> None:
        """Leave the progress line as it last was (the summary follows it)."""
        with self._lock:
            if self.in_place and self._progress:
                self.terminal.write("\n")
                self.terminal.flush()
            self._progress = ""

    def close(self) -> None:
        self.end_progress()
        with self._lock:
            self._file.close()


class _ConsoleHandler(logging.Handler):
    """``run``'s own records on the terminal, around the progress line."""

    def __init__(self, console: RunConsole) -> None:
        super().__init__()
        self.console = console

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = self.format(record)
        except Exception:  # a bad format argument must not stop the run
            self.handleError(record)
            return
        with self.console._lock:
            self.console._print(text)
