"""The pose sources ``swarmpath-mocap --source NAME`` can read: name -> factory (``source.SourceFactory``)."""

from __future__ import annotations

from services.mocap_bridge.motioncapture_source import make_motioncapture_source
from services.mocap_bridge.ros2_source import make_ros2_source
from services.mocap_bridge.sim_source import make_sim_source
from services.mocap_bridge.source import SourceFactory

SOURCES: dict[str, SourceFactory] = {"sim": make_sim_source, "motioncapture": make_motioncapture_source,
                                     "ros2": make_ros2_source}
