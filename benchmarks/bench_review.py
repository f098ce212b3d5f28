"""Looking back on a 50-drone minute (issue 26): how long the review's index takes to build, ``/state`` to
answer, the page to be drawn, and how much memory the server holds.

    .venv/bin/python benchmarks/bench_review.py [--drones 50] [--seconds 60] [--recording FILE.mcap]

Flies the recording first with ``swarmpath run`` (the benchmark's scenario, as a lab records it: swarm-wide
frames and setpoint batches) unless ``--recording`` names one; then serves it with ``swarmpath review`` and
asks it what the page asks. Prints the figures (docs/speed.md, "Looking back on a flight").
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from swarmpath.bench.live import bench_scenario  # noqa: E402
from swarmpath.live.processes import ProcessGroup, free_port  # noqa: E402

STATE_ASKS = 200
CHROMIUM = "/usr/bin/chromium"


def fly(drones: int, seconds: float, folder: Path, keep: Path | None) -> Path:
    scenario = folder / f"review-{drones}.yaml"
    scenario.write_text(yaml.safe_dump(bench_scenario(drones, seconds)))
    record = keep or folder / f"review-{drones}.mcap"
    result = subprocess.run([sys.executable, "-m", "swarmpath", "run", str(scenario), "--record", str(record),
                             "--json", "--timeout", str(seconds + 120)], cwd=ROOT, capture_output=True, text=True)
    if result.returncode not in (0, 4):
        raise SystemExit(f"the flight failed (exit {result.returncode}): {result.stderr[-1500:]}")
    return record


def get(url: str) -> tuple[float, object]:
    started = time.perf_counter()
    with urllib.request.urlopen(url, timeout=120) as r:
        body = json.load(r)
    return time.perf_counter() - started, body


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):  # the peak resident set
            return int(line.split()[1]) / 1024
    return float("nan")


def page_drawn_s(url: str) -> float:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--headless", "--no-sandbox", "--disable-gpu"])
        page = browser.new_page(viewport={"width": 1500, "height": 1100})
        started = time.perf_counter()
        page.goto(url)
        page.wait_for_function("document.querySelectorAll('canvas.plot[data-drawn=\"1\"]').length == 5 && "
                               "document.getElementById('drones').dataset.timeS !== undefined", timeout=120_000)
        drawn = time.perf_counter() - started
        browser.close()
    return drawn


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--recording", type=Path, help="review this recording (flown into it first if it is not there)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="swarmpath-review-") as tmp:
        record = args.recording if args.recording and args.recording.exists() else \
            fly(args.drones, args.seconds, Path(tmp), args.recording)
        port = free_port()
        procs = ProcessGroup(on_line=lambda _n, _l: None)
        started = time.perf_counter()
        server = procs.start("review", [sys.executable, "-m", "swarmpath", "review", str(record), "--port",
                                        str(port)], ready_prefix="review of ")
        try:
            procs.wait_ready_line(server, 600)
            ready_s = time.perf_counter() - started
            base = f"http://127.0.0.1:{port}/api/recordings/{record.name}"
            _, meta = get(f"{base}/meta")
            assert isinstance(meta, dict)
            duration = float(meta["duration_s"])
            rng = random.Random(1)
            state_s = sorted(get(f"{base}/state?t={rng.uniform(0, duration):.3f}")[0] for _ in range(STATE_ASKS))
            events_s, events = get(f"{base}/events")
            series_s = [get(f"{base}/series?name={name}")[0] for name in meta["series"]]
            drawn_s = page_drawn_s(f"http://127.0.0.1:{port}/review/{record.name}?t={duration / 2:.2f}")
            peak = rss_mb(server.proc.pid)
        finally:
            procs.stop()
        size_mb = record.stat().st_size / 1e6
    print(f"recording: {len(meta['drones'])} drones, {duration:.1f} s, {size_mb:.1f} MB; "
          f"{len(events)} events, {len(meta['series'])} series")
    print(f"index built and serving after {ready_s:.1f} s (swarmpath review start to its address)")
    p99 = state_s[int(0.99 * len(state_s))]
    print(f"/state: p50 {1e3 * statistics.median(state_s):.1f} ms, p99 {1e3 * p99:.1f} ms "
          f"({STATE_ASKS} random moments)")
    print(f"/events {1e3 * events_s:.1f} ms; /series median {1e3 * statistics.median(series_s):.1f} ms, "
          f"max {1e3 * max(series_s):.1f} ms")
    print(f"the page drawn (table, views, 5 plots) {drawn_s:.2f} s after it was asked for")
    print(f"server peak memory (VmHWM) {peak:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
