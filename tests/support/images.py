"""SwarmPath's two images for a test session, built once (``make image``'s and ``make image-ros2``'s script).

The compose test flies; the build does not, and takes about 2.5 minutes of this 2-core machine. The first test
to ask builds them in its engine and saves them to the session's cache folder; a later one, in an engine of its
own, loads that copy. tests/test_images.py asks first, on the worker beside the flights (tests/conftest.py
orders it so), so the compose test finds the copy waiting. A lock keeps a second asker waiting for the first.
"""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import ROOT, SESSION_HOME_ENV
from tests.support.docker_engine import Engine

IMAGES = {"swarmpath:latest": "", "swarmpath-ros2:latest": "ros2"}
"""Each image's tag and its extras (docker/build-image.sh's arguments)."""
BUILD_TIMEOUT_S = 600.0
SAVE_TIMEOUT_S = 300.0


def _folder() -> Path:
    folder = Path(os.environ[SESSION_HOME_ENV]) / "images"  # this session's alone: a copy never outlives its source
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def project_images(engine: Engine) -> dict[str, str]:
    """Both images in ``engine``; per tag, the line the build printed (which base it used)."""
    folder = _folder()
    saved, said_file = folder / "images.tar", folder / "said.json"
    with open(folder / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # held while building or loading: an asker waits for the other
        if said_file.is_file():
            loaded = engine.docker("load", "--quiet", "--input", str(saved), timeout=SAVE_TIMEOUT_S)
            assert loaded.returncode == 0, loaded.stderr
            return json.loads(said_file.read_text())
        said = {}
        for tag, extras in IMAGES.items():
            built = subprocess.run([str(ROOT / "docker" / "build-image.sh"), tag, *([extras] if extras else [])],
                                   cwd=ROOT, env={**engine.env, "PIP": str(Path(sys.executable).with_name("pip"))},
                                   capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
            assert built.returncode == 0, built.stdout + built.stderr
            said[tag] = built.stdout.strip()
        partial = saved.with_suffix(".partial")
        kept = engine.docker("save", "--output", str(partial), *IMAGES, timeout=SAVE_TIMEOUT_S)
        assert kept.returncode == 0, kept.stderr
        partial.rename(saved)
        said_file.write_text(json.dumps(said))  # last: its presence means the copy is whole
        return said
