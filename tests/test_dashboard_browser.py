"""The dashboard page in a real browser (Debian's Chromium driven by Playwright) against live services.

Needs /usr/bin/chromium: ``make test`` installs Debian's ``chromium`` package when run as root (CI is).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
import urllib.request
from pathlib import Path

import pytest

from swarmpath.live.processes import ProcessGroup, free_port
from tests.conftest import ROOT, SCENARIOS
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until

CHROMIUM = Path("/usr/bin/chromium")
UPDATE_FIGURES = "SWARMPATH_UPDATE_FIGURES"
"""Set to 1 to have the page's test write docs/dashboard.png (the README's picture)."""
TOKEN = "browser-test-token"
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (make test installs it as root)")


def swarm(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/swarm", timeout=5) as r:
        return json.load(r)


def states(port: int) -> set[str]:
    return {d.get("status", {}).get("state") for d in swarm(port)["drones"].values()}


BUTTONS_CLIPPED_JS = """[...document.querySelectorAll('#drones tbody button')].filter(b => {
  const r = b.getBoundingClientRect(), cell = b.parentElement.getBoundingClientRect();
  const section = document.getElementById('drones').parentElement.getBoundingClientRect();
  return r.width < 20 || r.right > Math.min(cell.right, section.right) + 0.5 || r.left < cell.left - 0.5
    || b.parentElement.scrollWidth > b.parentElement.clientWidth;  // overflowing: drawn as an ellipsis
}).map(b => b.closest('tr').dataset.drone + ' ' + b.textContent)"""
"""Each drone's row buttons that are cut off by their cell or stick out of the table's section (none: [])."""
CELLS_CUT_JS = """[...document.querySelectorAll('#drones tbody td:not(:nth-child(8)):not(:last-child)')]
  .filter(td => td.scrollWidth > td.clientWidth + 1).map(td => td.closest('tr').dataset.drone + ' ' + td.textContent)"""
"""Each drone's cells whose text does not fit (the safety reason, free text, may be shortened)."""


LIVE_PLOTS_DRAWN_JS = """document.querySelectorAll('#live-plots canvas.plot[data-drawn="1"]').length === 5
  && document.querySelector('#live-plots canvas').dataset.latest !== ''"""
LIVE_PAIR_TOLERANCE_M = 0.25
"""The plot is redrawn once a second from snapshots; the gate's pairs close at well under 0.25 m/s."""


def test_page_shows_the_swarm_and_its_controls_work(router: str, tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    port = free_port()
    gate = str(SCENARIOS / "gate.yaml")
    common = ["--connect", router, "--scenario", gate]
    procs = ProcessGroup()
    for name, module, extra in (("radio", "services.radio_bridge", []), ("mocap", "services.mocap_bridge", []),
                                ("planner", "services.planner", []),
                                ("follower", "services.follower", ["--drones", "cf1,cf2,cf3,cf4"]),
                                ("dashboard", "services.dashboard", ["--port", str(port), "--token", TOKEN,
                                                                     "--record-dir", str(tmp_path)])):
        procs.start(name, [sys.executable, "-m", module, *common, *extra])
    try:
        with open_session(router) as session:
            live = Liveliness(session)
            for key in ("radio/main", "mocap/main", "planner/main", "follower/cf1_to_cf4", "dashboard/main"):
                assert live.wait(f"swarm/alive/{key}"), key
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=[
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run"])
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            answer = {"token": "wrong-token"}  # what the user types when the page asks for the token
            page.on("dialog", lambda dialog: dialog.accept(answer["token"]))
            errors: list[str] = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("#drones tbody tr[data-drone='cf4']")
            page.wait_for_function("document.querySelectorAll('#services span[data-alive=true]').length >= 5")
            assert page.locator("#scenario").inner_text() == "scenario gate"

            page.click("button[data-cmd=takeoff]")  # the wrong token: refused, nothing moves
            page.wait_for_function("document.getElementById('message').textContent.includes('token refused')")
            assert states(port) == {"landed"}

            answer["token"] = TOKEN
            page.click("button[data-cmd=takeoff]")
            assert wait_until(lambda: states(port) == {"flying"}, 20)
            page.click("button[data-cmd=start]")
            before = {d: v["pose"]["position"] for d, v in swarm(port)["drones"].items()}
            page.wait_for_function("document.getElementById('mission').textContent.includes('running')")
            assert wait_until(lambda: all(abs(v["pose"]["position"][0] - before[d][0]) > 0.3
                                          for d, v in swarm(port)["drones"].items()), 15)
            rows = page.locator("#drones tbody tr")
            assert rows.count() == 4 and page.locator("#drones tbody tr.ok").count() == 4
            # the last 30 s plotted (issue 26): five plots, the smallest pair distance the swarm's now
            page.wait_for_function(LIVE_PLOTS_DRAWN_JS)
            shown = float(page.evaluate("document.querySelector('#live-plots canvas').dataset.latest"))
            now = [v["pose"]["position"] for v in swarm(port)["drones"].values()]
            closest = min(math.dist(a, b) for a, b in itertools.combinations(now, 2))
            assert abs(shown - closest) < LIVE_PAIR_TOLERANCE_M, (shown, closest)
            page.wait_for_function("[...document.querySelectorAll('#drones tbody tr td:nth-child(6)')]"
                                   ".every(td => / Hz$/.test(td.textContent))")  # the mocap bridge's body rates
            # the README's picture is rewritten only when asked (SWARMPATH_UPDATE_FIGURES=1): a test run
            # leaves the work tree as it found it
            asked = os.environ.get(UPDATE_FIGURES) == "1"
            picture = ROOT / "docs" / "dashboard.png" if asked else tmp_path / "page.png"
            page.screenshot(path=str(picture), full_page=True)
            assert picture.stat().st_size > 10_000  # a drawn page, not an empty one

            # each drone's own land and stop buttons are whole on the page (the stop was once clipped to a dot)
            assert page.evaluate(BUTTONS_CLIPPED_JS) == [], page.evaluate(BUTTONS_CLIPPED_JS)
            assert page.evaluate(CELLS_CUT_JS) == [], page.evaluate(CELLS_CUT_JS)
            page.click("button[data-cmd=land]")
            assert wait_until(lambda: states(port) == {"landed"}, 20)
            page.wait_for_function("[...document.querySelectorAll('#drones tbody tr td:nth-child(2)')]"
                                   ".every(td => td.textContent === 'landed')")
            page.click("#drones tbody tr[data-drone='cf2'] button.danger")  # that drone's own emergency stop
            assert wait_until(lambda: swarm(port)["drones"]["cf2"]["status"]["state"] == "emergency", 10)
            assert errors == [], errors
            browser.close()
    finally:
        procs.stop()


def test_the_page_survives_hostile_drone_ids(router: str, tmp_path: Path) -> None:
    """Finding 5: one pose on ``swarm/drone/__proto__/pose`` threw in the page on every frame and froze the
    live view. A dashboard without a scenario shows whatever ids it sees (up to 500): the page must cope."""
    import time

    from playwright.sync_api import sync_playwright

    from shared import messages as m

    port = free_port()
    procs = ProcessGroup()
    procs.start("dashboard", [sys.executable, "-m", "services.dashboard", "--connect", router, "--port", str(port),
                              "--token", TOKEN, "--record-dir", str(tmp_path)])
    errors: list[str] = []
    try:
        with open_session(router) as session:
            assert Liveliness(session).wait("swarm/alive/dashboard/main")
            ids = ("__proto__", "constructor", "hasOwnProperty", "cf1")
            pubs = {d: session.declare_publisher(f"swarm/drone/{d}/pose") for d in ids}

            def publish(x: float) -> None:
                for k, pub in enumerate(pubs.values()):
                    pub.put(m.encode(m.Pose(stamp_ns=time.time_ns(), seq=0, position=(x, float(k), 1.0),
                                            orientation=(0.0, 0.0, 0.0, 1.0))))

            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=str(CHROMIUM), args=[
                    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--no-first-run"])
                page = browser.new_page()
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                page.goto(f"http://127.0.0.1:{port}/")
                for step in range(40):  # 2 s of frames while the page draws
                    publish(0.01 * step)
                    time.sleep(0.05)
                page.wait_for_selector("#drones tbody tr[data-drone='__proto__']")
                page.wait_for_selector("#drones tbody tr[data-drone='cf1']")
                assert page.locator("#drones tbody tr").count() == 4
                browser.close()
            for pub in pubs.values():
                pub.undeclare()
    finally:
        procs.stop()
    assert errors == [], errors


def test_the_review_page_shows_the_recording_at_t_plays_and_jumps_to_an_event(tmp_path: Path) -> None:
    """Issue 26: ``swarmpath review`` on an experiment's recording, opened at ?t=7.3: the table holds the
    recording's positions then; Play moves the cursor; an event's click puts the cursor on it; the plots
    are drawn."""
    import subprocess

    from playwright.sync_api import sync_playwright

    from tests.support.recordings import last_frame_positions

    record = tmp_path / "obstacles.mcap"
    flown = subprocess.run([sys.executable, "-m", "swarmpath", "experiment", str(SCENARIOS / "obstacles.yaml"),
                            "--record", str(record)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert flown.returncode == 0, flown.stderr
    port = free_port()
    procs = ProcessGroup()
    server = procs.start("review", [sys.executable, "-m", "swarmpath", "review", str(record), "--port", str(port)],
                         ready_prefix="review of ")
    errors: list[str] = []
    try:
        procs.wait_ready_line(server, 60)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=["--headless", "--no-sandbox",
                                                                             "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(f"http://127.0.0.1:{port}/review/obstacles.mcap?t=7.3")
            page.wait_for_selector("#drones[data-time-s='7.300']")
            for drone, position in last_frame_positions(record, 7.3).items():
                cells = page.locator(f"#drones tbody tr[data-drone='{drone}'] td").all_inner_texts()
                assert cells[1:4] == [f"{v:.2f}" for v in position], (drone, cells, position)
            page.wait_for_function("document.querySelectorAll('canvas.plot[data-drawn=\"1\"]').length == 5")
            asked = os.environ.get(UPDATE_FIGURES) == "1"  # the README's picture, rewritten only when asked
            page.screenshot(path=str(ROOT / "docs" / "review.png" if asked else tmp_path / "review.png"),
                            full_page=True)
            page.click("#play")
            page.wait_for_function("parseFloat(document.getElementById('timeline').dataset.timeS) > 7.6")
            page.click("#play")  # paused
            paused = float(page.get_attribute("#timeline", "data-time-s") or "nan")
            page.wait_for_timeout(300)  # a cursor left alone stays put (a check of absence: waited for on purpose)
            assert float(page.get_attribute("#timeline", "data-time-s") or "nan") == paused
            start = page.locator("#events li[data-kind='command']", has_text="start")
            at = float(start.get_attribute("data-t") or "nan")
            start.click()
            page.wait_for_function(f"document.getElementById('timeline').dataset.timeS === '{at:.3f}'")
            page.wait_for_selector(f"#drones[data-time-s='{at:.3f}']")
            assert page.url.endswith(f"?t={at:.2f}")
            page.click("#next-event")
            assert float(page.get_attribute("#timeline", "data-time-s") or "nan") > at
            browser.close()
    finally:
        procs.stop()
    assert errors == [], errors


PAGES = 3
BIG_SWARM = 50
API_AGE_P99_LIMIT_S = 0.100
"""Issue 12: with 50 drones and three pages open, pose ages in the API stay under this (p99). Issue 24: with
the browser at normal priority, as a lab's is (docs/speed.md, "The dashboard beside an unniced browser")."""
PAGE_AGE_MEDIAN_LIMIT_S = 0.5
PAGE_AGE_P99_LIMIT_S = 1.0
"""What the pages show, held here (issue 12 saw 6 s, growing); docs/speed.md has what was measured."""
API_POLL_PERIOD_S = 0.1
"""The API's pose ages are sampled this often through the flight, by a process of its own started before the
pages load: a percentile over time (about 175 polls of the ~18 s flight here, alone or beside two busy loops),
not over the pages' slower loop, where one stall of the machine was 2 % of them."""
API_MIN_POLLS = 30
"""Fewer polls of every drone than this and the percentile would say little. CI once saw 24, from a poller
that waited a period after each answer and started only once the pages had loaded."""
PAGE_MIN_READS = 10
"""Fewest reads of each page's table for its percentiles (alone: about 100; beside two busy loops: 15-25, the
pages loading side by side; one after the other they missed most of the flight there, 3-5)."""
PAGE_AGES_JS = ("[...document.querySelectorAll('#drones tbody tr td:nth-child(5)')].map(td => td.textContent)"
                ".filter(t => t.endsWith(' ms') || t.endsWith(' s'))"
                ".map(t => t.endsWith(' ms') ? parseFloat(t) / 1000 : parseFloat(t))")  # '136 ms', '1.2 s'
PAGE_SAMPLER_JS = f"""() => {{ window.__ages = []; window.__sampling = false;
  setInterval(() => {{ if (window.__sampling) window.__ages.push(...({PAGE_AGES_JS})); }}, 100); }}"""
"""Each page reads its own table ten times a second while ``window.__sampling``: what it shows, sampled by
itself (a test process starved of CPU would read it less often, not fresher)."""


def test_three_pages_watch_fifty_drones_for_a_whole_mission_and_see_fresh_poses(tmp_path: Path) -> None:
    """``swarmpath run`` flies 50 drones (take-off, the course, landing) while three browser pages watch:
    the pose ages the API gives stay under 100 ms at the 99th percentile, and what the pages show never
    backs up (the issue saw poses 6 s old on one page, and growing: a backlog in ingestion and in the feed).

    The browser runs at normal priority, as a lab's does. Starved, the pages draw later, never older
    snapshots."""
    import subprocess

    import numpy as np
    import yaml
    from playwright.sync_api import sync_playwright

    from swarmpath.bench.live import bench_scenario

    scenario = tmp_path / "fifty.yaml"
    scenario.write_text(yaml.safe_dump(bench_scenario(BIG_SWARM, 2.0)))
    port = free_port()
    run_log = tmp_path / "run.log"
    run_log_file = run_log.open("w")
    run = subprocess.Popen([sys.executable, "-m", "swarmpath", "run", str(scenario), "--dashboard-port", str(port),
                            "--record", str(tmp_path / "fifty.mcap"), "--timeout", "90"],
                           stdout=run_log_file, stderr=subprocess.STDOUT, cwd=ROOT)
    poller: subprocess.Popen[str] | None = None
    try:
        assert wait_until(lambda: _answers(port), 60), "the dashboard never answered"
        # the API is watched from now on, the whole flight, however long the pages take to load beside it
        poller = subprocess.Popen([sys.executable, "-m", "tests.support.api_poller", str(port),
                                   str(API_POLL_PERIOD_S)], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                                  start_new_session=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=[  # at normal priority
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run"])
            pages = [browser.new_page(viewport={"width": 1500, "height": 950}) for _ in range(PAGES)]
            for page in pages:  # the three load side by side, as tabs do
                page.goto(f"http://127.0.0.1:{port}/", wait_until="commit")
            for page in pages:
                page.wait_for_selector(f"#drones tbody tr[data-drone='cf{BIG_SWARM}']")
                page.evaluate(PAGE_SAMPLER_JS)
            assert poller.stdout is not None and poller.stdout.readline().strip() == "flying", \
                f"no drone flew: {run_log.read_text()[-2000:]}"
            for page in pages:  # each page samples what it shows, at its own pace, while the swarm is up
                page.evaluate("window.__sampling = true")
            polled = json.loads(poller.communicate(timeout=120)[0].strip().splitlines()[-1])
            page_ages = [page.evaluate("window.__sampling = false, window.__ages") for page in pages]
            browser.close()
        code = run.wait(timeout=60)
        assert code == 0, f"the mission did not complete (exit {code}): {run_log.read_text()[-2000:]}"
    finally:
        if poller is not None and poller.poll() is None:
            poller.kill()
            poller.wait(timeout=10)
        if run.poll() is None:
            run.terminate()
            run.wait(timeout=30)
        run_log_file.close()
    api_ages = polled["ages"]
    # enough to speak of: a flight of ~10 s gives ~90 polls of every drone (a poll waits 0.1 s after the last)
    assert polled["polls"] > API_MIN_POLLS and all(len(a) > PAGE_MIN_READS * BIG_SWARM for a in page_ages), \
        f"too few samples: API {polled['polls']} polls in {polled['flying_s']:.1f} s of flight (answers took " \
        f"{polled['answer_p50_s'] * 1e3:.0f} ms at the median), pages {[len(a) // BIG_SWARM for a in page_ages]} reads"
    api_p99 = float(np.percentile(api_ages, 99))
    page_p50 = [float(np.percentile(ages, 50)) for ages in page_ages]
    page_p99 = [float(np.percentile(ages, 99)) for ages in page_ages]
    print(f"pose age: API p99 {api_p99 * 1e3:.0f} ms ({polled['polls']} polls in {polled['flying_s']:.1f} s); "
          f"pages ({', '.join(str(len(a) // BIG_SWARM) for a in page_ages)} reads) "
          f"p50 {', '.join(f'{a * 1e3:.0f}' for a in page_p50)} ms, "
          f"p99 {', '.join(f'{a * 1e3:.0f}' for a in page_p99)} ms")
    assert api_p99 < API_AGE_P99_LIMIT_S, f"API pose age p99 {api_p99 * 1e3:.0f} ms"
    assert max(page_p50) < PAGE_AGE_MEDIAN_LIMIT_S, f"page pose age median {max(page_p50) * 1e3:.0f} ms"
    assert max(page_p99) < PAGE_AGE_P99_LIMIT_S, f"page pose age p99 {max(page_p99) * 1e3:.0f} ms"


def _answers(port: int) -> bool:
    try:
        return bool(swarm(port)["drones"])
    except OSError:
        return False
