"""What every SwarmPath process that speaks ROS 2 shares, without importing ROS 2: whether it is installed, and
where DDS discovery may reach. Loopback unless asked: Fast DDS otherwise multicasts discovery on every interface."""

from __future__ import annotations

import importlib.util
import os

DISCOVERY_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
INSTALL_HINT = "pip install 'swarmpath[ros2]' (rclpy and the standard messages of ROS 2 Jazzy)"
COMMANDS_HELP = ("offer /swarmpath/{takeoff,start,land,estop} (std_srvs/Trigger): anyone on the DDS domain may call "
                 "them (DDS has no authentication unless SROS2 is set up)")
NETWORK_HELP = f"DDS discovery beyond this machine (default: loopback, unless {DISCOVERY_ENV} is set)"
"""The help of the flags every process that speaks ROS 2 shares (``run`` passes them on)."""
NEEDED = ("rclpy", "geometry_msgs", "nav_msgs", "visualization_msgs", "diagnostic_msgs", "std_srvs")


def ros2_missing() -> str | None:
    """Why ROS 2 cannot be used here (None: it can), naming what to install."""
    missing = [name for name in NEEDED if importlib.util.find_spec(name) is None]
    return f"ROS 2 is not installed (no {', '.join(missing)}): {INSTALL_HINT}" if missing else None


def discovery_range(network: bool) -> str:
    """DDS discovery on loopback unless the user chose (the variable set, or ``network``); which, in words."""
    if DISCOVERY_ENV in os.environ:
        return f"DDS discovery {os.environ[DISCOVERY_ENV]} (as {DISCOVERY_ENV} says)"
    if network:
        return "DDS discovery on the network (ROS 2's default: the subnet), as --ros2-network asks"
    os.environ[DISCOVERY_ENV] = "LOCALHOST"
    return f"DDS discovery on this machine only ({DISCOVERY_ENV}=LOCALHOST; --ros2-network to reach others)"
