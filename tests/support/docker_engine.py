"""A Docker engine for a test: the one running (``DOCKER_HOST``, or the default socket), else one the test starts
as root with no bridge and no iptables rules (host networking only), its data, state and socket in a folder of
its own, stopped and removed by :meth:`Engine.close`."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0


class EngineUnavailable(Exception):
    """No engine runs and none can be started here (the reason, one line)."""


class Engine:
    def __init__(self) -> None:
        self.client = shutil.which("docker") or ""
        self.env = dict(os.environ)
        self.proc: subprocess.Popen[bytes] | None = None
        self.folder: Path | None = None
        if not self.client:
            raise EngineUnavailable("no docker client (apt-get install docker.io)")
        if self._answers():
            return
        if os.geteuid() != 0 or not shutil.which("dockerd"):
            raise EngineUnavailable("no Docker engine runs and none can be started (needs root and dockerd)")
        self.folder = Path(tempfile.mkdtemp(prefix="spdocker"))  # short: a socket's path has at most 107 bytes
        socket = f"unix://{self.folder}/docker.sock"
        self.log = open(self.folder / "dockerd.log", "wb")  # noqa: SIM115 (closed in close())
        self.proc = subprocess.Popen(
            ["dockerd", "--bridge=none", "--iptables=false", "--ip6tables=false", "--data-root",
             str(self.folder / "data"), "--exec-root", str(self.folder / "exec"), "--pidfile",
             str(self.folder / "docker.pid"), "-H", socket], stdout=self.log, stderr=subprocess.STDOUT,
            start_new_session=True)
        self.env["DOCKER_HOST"] = socket
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self._answers():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                tail = (self.folder / "dockerd.log").read_text(errors="replace")[-2000:]
                self.close()
                raise EngineUnavailable(f"dockerd did not start: {tail}")
            time.sleep(0.2)  # polling the engine's readiness (it has no ready line to wait on)

    def _answers(self) -> bool:
        return subprocess.run([self.client, "info", "--format", "{{.ServerVersion}}"], env=self.env,
                              capture_output=True, timeout=30).returncode == 0

    def docker(self, *args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
        return subprocess.run([self.client, *args], env=self.env, capture_output=True, text=True, timeout=timeout)

    def close(self) -> None:
        """Stop the engine if this started it (its containers with it), and remove its folder."""
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, 9)
                self.proc.wait()
            self.log.close()
            self.proc = None
        if self.folder is not None:
            for point in sorted(mounts_under(self.folder), reverse=True):  # dockerd leaves exec/netns/default
                subprocess.run(["umount", point], capture_output=True, timeout=30)
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None


def mounts_under(folder: Path) -> list[str]:
    """The mount points in ``folder`` (from /proc/mounts)."""
    prefix = f"{folder}/"
    with open("/proc/mounts") as mounts:
        return [fields[1] for line in mounts if (fields := line.split())[1].startswith(prefix)]
