"""Finding 6: hostile files. The MCAP tools stream with bounded memory; a bad file is one line and exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.support.hostile_files import zip_bomb

PEAK_RSS_PROBE = """
import resource, subprocess, sys
child = subprocess.run([sys.executable, "-m", "swarmpath", *sys.argv[1:]], capture_output=True, text=True)
peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss // 1024
print(child.returncode, peak_mb)
print(child.stderr, file=sys.stderr, end="")
"""


def run_measured(*args: str) -> tuple[int, int, str]:
    """``swarmpath ARGS`` in a child; its exit code, peak resident memory [MB] and stderr."""
    probe = subprocess.run([sys.executable, "-c", PEAK_RSS_PROBE, *args], cwd=ROOT, capture_output=True, text=True,
                           timeout=120)
    code, peak = probe.stdout.split()
    return int(code), int(peak), probe.stderr


@pytest.mark.parametrize("claimed", [None, 1000], ids=["claims-its-size", "lies-about-its-size"])
@pytest.mark.parametrize("command", ["report", "replay", "export-foxglove"])
def test_a_decompression_bomb_is_refused_with_bounded_memory(tmp_path: Path, command: str, claimed) -> None:
    """A 33 KB file with 1 GiB of compressed zeros took ``report`` to 2.1 GB."""
    bomb = tmp_path / "bomb.mcap"
    assert zip_bomb(bomb, claimed_size=claimed) < 100_000
    args = [command, str(bomb)] + ([str(tmp_path / "out.mcap")] if command == "export-foxglove" else [])
    if command == "replay":
        args += ["--connect", "tcp/127.0.0.1:9"]  # refused before any session opens
    else:
        args += ["--scenario", str(ROOT / "scenarios" / "gate.yaml")]
    code, peak_mb, stderr = run_measured(*args)
    assert code == 2, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert "decompresses to more than" in stderr or "uncompressed, more than" in stderr, stderr
    assert peak_mb < 400, f"{command} peaked at {peak_mb} MB on a {bomb.stat().st_size} byte file"
