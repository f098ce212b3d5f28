"""Every command in the README's and docs' shell blocks still exists and takes the flags it is shown with:
``swarmpath SUB`` and each service's command answer ``--help`` naming every ``--flag`` the line uses, and each
``make TARGET`` is a target of the Makefile. (Flying them is the other tests' work.)"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SERVICES = {"swarmpath-planner": "services.planner", "swarmpath-follower": "services.follower",
            "swarmpath-mocap": "services.mocap_bridge", "swarmpath-radio": "services.radio_bridge",
            "swarmpath-dashboard": "services.dashboard", "swarmpath-ros2": "services.ros2_bridge"}
BLOCK = re.compile(r"```(?:sh|bash|shell)\n(.*?)```", re.S)


def shell_lines(path: Path) -> list[str]:
    """The command lines of ``path``'s shell blocks (continuations joined, comments cut)."""
    lines = []
    for block in BLOCK.findall(path.read_text()):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #", 1)[0].strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def commands() -> list[tuple[str, str]]:
    found = []
    for path in DOCUMENTS:
        for line in shell_lines(path):
            try:
                words = shlex.split(line.replace("&", " "))
            except ValueError:  # a shell construct shlex cannot read: not ours to check
                continue
            if words and (Path(words[0]).name in ("swarmpath", *SERVICES) or words[0] == "make"):
                found.append((path.relative_to(ROOT).as_posix(), line))
    return found


_HELP: dict[tuple[str, ...], str] = {}


def help_of(program: str, *sub: str) -> str:
    """``program [SUB...] --help``, run once per command."""
    if (program, *sub) not in _HELP:
        module = SERVICES.get(program, "swarmpath")
        done = subprocess.run([sys.executable, "-m", module, *sub, "--help"], cwd=ROOT, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        _HELP[(program, *sub)] = done.stdout
    return _HELP[(program, *sub)]


def make_targets() -> set[str]:
    return set(re.findall(r"(?m)^([a-z][a-z0-9-]*):", (ROOT / "Makefile").read_text()))


def test_the_documents_show_commands_at_all() -> None:
    shown = commands()
    assert len(shown) > 30 and any(path == "README.md" for path, _ in shown), shown


@pytest.mark.parametrize(("path", "line"), commands())
def test_each_shown_command_exists_with_the_flags_it_is_shown_with(path: str, line: str) -> None:
    words = shlex.split(line.replace("&", " "))
    program = Path(words[0]).name
    if program == "make":
        assert set(w for w in words[1:] if "=" not in w) <= make_targets(), (path, line)
        return
    sub: list[str] = []
    if program == "swarmpath" and len(words) > 1 and not words[1].startswith("-"):
        sub = words[1:3] if words[1] == "secure" else words[1:2]  # secure's own subcommands: init
    text = help_of(program, *sub)
    flags = {part.split("=", 1)[0] for w in words for part in w.strip("[]").split("|") if part.startswith("--")}
    missing = [f for f in flags if f not in text]
    assert not missing, f"{path}: {line!r}: {missing} not in {program} {' '.join(sub)} --help"
