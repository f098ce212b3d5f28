"""``make firmware``: the Crazyflie firmware's Linux build (``cf2``, CrazySim's fork) from
``$SWARMPATH_FIRMWARE_SRC``, with SwarmPath's patches (``swarmpath/sitl/patches/``, each saying why), into a
cache folder, once per source and patch set.

The source is copied (it may be read-only), made a git repository of one commit (the firmware's version
script runs ``git rev-parse HEAD``), patched, then configured and built with the host's cmake and gcc. A
missing source, tool or failed step is one line naming it (:class:`FirmwareBuildError`).

    python -m swarmpath.sitl.build            # prints the path of cf2
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

SOURCE_ENV = "SWARMPATH_FIRMWARE_SRC"
CACHE_ENV = "SWARMPATH_FIRMWARE_CACHE"
FORK = "https://github.com/llanesc/crazyflie-firmware"
BRANCH = "sitl-release"
PINNED_COMMIT = "6a4d2d006ba3c394949582c1c2eedd4b84fce17e"
WHERE_TO_GET = (f"git clone -b {BRANCH} --recursive {FORK} && git -C crazyflie-firmware checkout {PINNED_COMMIT}, "
                f"then set {SOURCE_ENV} to that folder")
PATCHES = Path(__file__).with_name("patches")
BINARY = Path("sitl_make") / "build" / "cf2"
STEP_TIMEOUT_S = 600.0
TOOLS = ("cmake", "make", "gcc", "git", "patch")


class FirmwareBuildError(Exception):
    """Why ``cf2`` could not be built: one line for the user."""


def source_dir() -> Path:
    """The firmware source named by ``$SWARMPATH_FIRMWARE_SRC``; an unset or wrong one says where to get it."""
    value = os.environ.get(SOURCE_ENV, "")
    if not value:
        raise FirmwareBuildError(f"{SOURCE_ENV} is not set: {WHERE_TO_GET}")
    src = Path(value).expanduser()
    if not (src / "sitl_make" / "CMakeLists.txt").is_file():
        raise FirmwareBuildError(f"{SOURCE_ENV}={value} holds no crazyflie-firmware SITL source "
                                 f"(no sitl_make/CMakeLists.txt): {WHERE_TO_GET}")
    return src


def patches() -> list[Path]:
    return sorted(PATCHES.glob("*.patch"))


def build_key(src: Path) -> str:
    """A digest of every source file (path and bytes) and every patch: a changed source or patch builds anew."""
    digest = hashlib.sha256()
    for root, dirs, files in os.walk(src):
        dirs[:] = sorted(d for d in dirs if d not in (".git", "build"))
        for name in sorted(files):
            path = Path(root, name)
            digest.update(str(path.relative_to(src)).encode() + b"\0")
            if not path.is_symlink():
                digest.update(path.read_bytes())
    for patch in patches():
        digest.update(patch.name.encode() + b"\0" + patch.read_bytes())
    return digest.hexdigest()[:16]


def cache_root() -> Path:
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "swarmpath" / "firmware"


def _run(step: str, argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> None:
    try:
        done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=STEP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise FirmwareBuildError(f"firmware build: {step} took more than {STEP_TIMEOUT_S:.0f} s") from None
    if done.returncode != 0:
        last = (done.stderr.strip() or done.stdout.strip()).splitlines()[-1:] or ["no output"]
        raise FirmwareBuildError(f"firmware build: {step} failed (exit {done.returncode}): {last[0][:300]}")


def build(src: Path | None = None, jobs: int | None = None) -> Path:
    """The path of ``cf2`` for ``src`` (default: ``$SWARMPATH_FIRMWARE_SRC``), built if the cache lacks it."""
    src = src or source_dir()
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        raise FirmwareBuildError(f"firmware build needs {', '.join(missing)} (apt-get install cmake build-essential "
                                 "git patch)")
    folder = cache_root() / build_key(src)
    binary = folder / BINARY
    if binary.is_file():
        return binary
    work = folder.with_name(folder.name + f".building-{os.getpid()}")
    shutil.rmtree(work, ignore_errors=True)
    try:
        shutil.copytree(src, work, ignore=shutil.ignore_patterns(".git", "build"))
        for path in [work, *work.rglob("*")]:
            if not path.is_symlink():
                path.chmod(path.stat().st_mode | 0o200)  # a read-only source stays so; the copy is ours
        git = ["git", "-c", "user.name=swarmpath", "-c", "user.email=swarmpath@localhost",
               "-c", "init.defaultBranch=main"]
        _run("git init", [*git, "init", "-q"], work)
        _run("git add", [*git, "add", "-A"], work)
        _run("git commit", [*git, "commit", "-q", "-m", f"source of {src}", "--no-verify"], work)
        for patch in patches():
            _run(f"patch {patch.name}", ["patch", "-p1", "--forward", "-s", "-i", str(patch)], work)
        build_dir = work / "sitl_make" / "build"
        build_dir.mkdir(parents=True, exist_ok=True)
        # the version script runs `python`: this interpreter's folder first, so a host with only python3 builds
        env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
        if shutil.which("python", path=env["PATH"]) is None:
            shim = work / ".python-shim"
            shim.mkdir()
            (shim / "python").symlink_to(sys.executable)
            env["PATH"] = f"{shim}{os.pathsep}{env['PATH']}"
        _run("cmake", ["cmake", "..", "-DCMAKE_BUILD_TYPE=Release"], build_dir, env)
        _run("make cf2", ["make", f"-j{jobs or os.cpu_count() or 2}", "cf2"], build_dir, env)
        if not (work / BINARY).is_file():
            raise FirmwareBuildError(f"firmware build: make finished but {BINARY} is missing")
        shutil.rmtree(folder, ignore_errors=True)
        work.rename(folder)  # whole or not at all: a build cut short never passes for a built one
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return binary


def main(argv: list[str] | None = None) -> int:
    try:
        print(build())
    except FirmwareBuildError as exc:
        print(f"swarmpath firmware: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
