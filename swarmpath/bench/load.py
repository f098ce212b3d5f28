"""What a lab's workstation does beside a flight, as separate processes: ``python -m swarmpath.bench.load KIND``.

Kinds: ``pages`` (Chromium pages on the dashboard, through Playwright), ``busy`` (a busy loop per core),
``sweep`` (16-run ``swarmpath sweep`` over every core, one after another), ``disk`` (1 GB written with
fsync, again and again). Each runs until it is sent SIGTERM. :func:`start_load` starts one in a session of
its own, as a browser or a build started from the desktop is: with the kernel's autogroups its processes
then form a scheduling group of their own, as a lab's do. Nothing is niced.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
KINDS = ("pages", "busy", "sweep", "disk")
CHROMIUM = Path("/usr/bin/chromium")
PAGES = 3
SWEEP_VALUES = [f"{12.0 + 0.1 * i:.1f}" for i in range(16)]
"""16 values of the impedance damping: a 16-run sweep of the gate."""
DISK_BYTES = 1 << 30
DISK_CHUNK_BYTES = 1 << 20
DISK_FSYNC_EVERY = 64
"""The writer fsyncs every this many chunks (64 MB), and at the end of each file."""
STOP_WAIT_S = 10.0


def start_load(kind: str, dashboard_url: str = "") -> subprocess.Popen[bytes]:
    """Start load ``kind`` in a new session; its output goes to /dev/null. Stop it with :func:`stop_load`."""
    if kind not in KINDS:
        raise ValueError(f"unknown load {kind!r} (known: {', '.join(KINDS)})")
    return subprocess.Popen([sys.executable, "-m", "swarmpath.bench.load", kind, "--url", dashboard_url], cwd=ROOT,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def stop_load(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM the load's whole session (its browser, its workers), then SIGKILL what is left; reap it."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=STOP_WAIT_S)
            if sig == signal.SIGTERM:
                os.killpg(proc.pid, signal.SIGKILL)  # workers that outlived their parent
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            pass
        break
    proc.wait()


def _busy(stop: threading.Event) -> None:
    workers = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 1)]
    stop.wait()
    for w in workers:
        w.kill()
        w.wait()


def _sweep(stop: threading.Event) -> None:
    argv = [sys.executable, "-m", "swarmpath", "sweep", "scenarios/gate.yaml", "--set",
            "impedance.damping=" + ",".join(SWEEP_VALUES), "--jobs", str(os.cpu_count() or 1), "--json"]
    while not stop.is_set():
        sweep = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while sweep.poll() is None and not stop.wait(0.2):
            pass
        if sweep.poll() is None:
            sweep.terminate()
            sweep.wait()


def _disk(stop: threading.Event) -> None:
    chunk = os.urandom(DISK_CHUNK_BYTES)
    with tempfile.TemporaryDirectory(prefix="swarmpath-load-", dir=ROOT) as tmp:  # on the disk, not tmpfs
        path = Path(tmp) / "gigabyte"
        while not stop.is_set():
            with path.open("wb") as f:
                for i in range(DISK_BYTES // DISK_CHUNK_BYTES):
                    if stop.is_set():
                        break
                    f.write(chunk)
                    if (i + 1) % DISK_FSYNC_EVERY == 0:
                        f.flush()
                        os.fsync(f.fileno())
                f.flush()
                os.fsync(f.fileno())
            path.unlink()


def _pages(stop: threading.Event, url: str) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=[
            "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run"])
        pages = [browser.new_page(viewport={"width": 1500, "height": 950}) for _ in range(PAGES)]
        for page in pages:
            page.goto(url)
        while not stop.wait(0.5):
            for page in pages:
                page.evaluate("document.querySelectorAll('#drones tbody tr').length")  # as a user's scrolling
        browser.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swarmpath.bench.load", description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=KINDS)
    parser.add_argument("--url", default="", help="the dashboard (pages)")
    args = parser.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    if args.kind == "pages":
        if not args.url:
            print("python -m swarmpath.bench.load pages: --url is required", file=sys.stderr)
            return 2
        _pages(stop, args.url)
    else:
        {"busy": _busy, "sweep": _sweep, "disk": _disk}[args.kind](stop)
    return 0


if __name__ == "__main__":
    sys.exit(main())
