"""SwarmPath's images as ``make image`` and ``make image-ros2`` build them here: without a registry, on a base made
from Debian's packages, each service's entry point in them, and nothing of this machine's pip settings.

They are built once a session (tests/support/images.py): this test runs first, beside the flights, and the
compose test (tests/test_compose_up.py) loads what it built."""

from __future__ import annotations

import shutil
from collections.abc import Iterator

import pytest

from tests.support.docker_engine import Engine, EngineUnavailable
from tests.support.images import IMAGES, project_images

ENTRY_POINTS = ("swarmpath", "swarmpath-planner", "swarmpath-follower", "swarmpath-mocap", "swarmpath-radio",
                "swarmpath-dashboard")
"""The console scripts docker-compose.yml's services run; the ROS 2 image has ``swarmpath-ros2`` besides."""


@pytest.fixture(scope="module")
def images() -> Iterator[tuple[Engine, dict[str, str]]]:
    if shutil.which("docker-compose") is None:  # as the compose test: an image nobody brings up is not built
        pytest.skip("no docker-compose (apt-get install docker-compose; make test installs it as root)")
    try:
        engine = Engine()
    except EngineUnavailable as exc:
        pytest.skip(f"no Docker engine: {exc}")
    try:
        yield engine, project_images(engine)
    finally:
        engine.close()


def _in(engine: Engine, image: str, script: str) -> tuple[int, str]:
    """Run ``script`` in a container of ``image`` with no network at all; its exit code and output."""
    done = engine.docker("run", "--rm", "--network", "none", "--entrypoint", "sh", image, "-c", script, timeout=120)
    return done.returncode, done.stdout + done.stderr


def test_each_image_says_in_one_line_which_base_it_was_built_on(images) -> None:
    _, said = images
    assert set(said) == set(IMAGES)
    for tag, line in said.items():
        assert len(line.splitlines()) == 1 and line.startswith(f"make image: {tag} on base "), line
        assert "made from Debian's packages" in line or "base python:3.11-slim" in line, line


@pytest.mark.parametrize("tag", list(IMAGES))
def test_every_service_starts_from_the_image_and_no_host_pip_setting_is_in_it(images, tag: str) -> None:
    engine, _ = images
    scripts = [*ENTRY_POINTS, *(["swarmpath-ros2"] if IMAGES[tag] else [])]
    code, out = _in(engine, tag, " && ".join(f"{s} --help >/dev/null" for s in scripts))
    assert code == 0, out
    # the build's wheels came in a bind mount (its empty mount point stays) and pip's settings not at all
    code, out = _in(engine, tag, "pip config list; ls -A /wheels; ls /root/.config/pip /etc/pip.conf 2>&1 || true")
    assert code == 0 and "global." not in out and ".whl" not in out and out.count("No such file") == 2, out


def test_the_ros2_image_has_rclpy_with_fast_dds_and_the_message_types_the_bridge_speaks(images) -> None:
    engine, _ = images
    probe = ("import rclpy, geometry_msgs.msg, nav_msgs.msg, visualization_msgs.msg, diagnostic_msgs.msg,"
             " std_srvs.srv; rclpy.init(); node = rclpy.create_node('probe');"
             " print(node.get_name(), rclpy.get_rmw_implementation_identifier()); node.destroy_node();"
             " rclpy.shutdown()")
    env = "RMW_IMPLEMENTATION=rmw_fastrtps_cpp ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
    code, out = _in(engine, "swarmpath-ros2:latest", f'{env} python -c "{probe}"')
    assert code == 0 and out.strip().endswith("probe rmw_fastrtps_cpp"), out
