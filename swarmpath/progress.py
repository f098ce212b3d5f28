"""Progress bars for long batches (sweeps, scene and forest campaigns, the safety campaigns): drawn by rich
on a terminal, nothing at all when the output is not one (a log, CI, a pipe)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn

Advance = Callable[[float], None]
"""Takes how far along the batch is, in the bar's own units (a fraction, runs, tests)."""


@contextmanager
def progress_bar(description: str, total: float = 1.0, counted: bool = False,
                 stream: TextIO | None = None) -> Iterator[Advance]:
    """A bar of ``total`` on ``stream`` (default stderr) if it is a terminal; the callable sets how far along.
    ``counted``: show "done/total" (whole items) rather than a percentage."""
    stream = stream or sys.stderr
    if not stream.isatty():
        yield lambda _done: None
        return
    amount = MofNCompleteColumn() if counted else TaskProgressColumn()
    with Progress(TextColumn("{task.description}"), BarColumn(), amount, TimeRemainingColumn(),
                  console=Console(file=stream)) as bar:
        task = bar.add_task(description, total=total)
        yield lambda done: bar.update(task, completed=done)
