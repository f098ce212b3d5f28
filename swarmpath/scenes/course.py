"""The course every generated scene shares: start (-3.5, 0), goal (3.5, 0), a ring formation, one pole type."""

from __future__ import annotations

from typing import Any

import numpy as np

START = (-3.5, 0.0)
GOAL = (3.5, 0.0)
POLE = {"radius": 0.05, "r_apf": 0.45, "r_imp": 0.28}
FORMATION_RADIUS_M = 0.6


def course_dict(name: str, description: str, drones: int, poles: list[np.ndarray],
                arena: dict[str, list[float]]) -> dict[str, Any]:
    """A scenario mapping on the generated scenes' course (``START`` to ``GOAL``, a ring formation), with
    ``poles`` (centres [m, world]) of the ``POLE`` kind in ``arena``."""
    return {
        "name": name,
        "description": description,
        "drones": drones,
        "altitude": 1.0,
        "start": list(START),
        "goal": list(GOAL),
        "formation": {"radius": FORMATION_RADIUS_M, "rotation_deg": 0},
        "obstacles": [{"name": f"pole{i + 1}", "center": [round(float(x), 3), round(float(y), 3)], **POLE}
                      for i, (x, y) in enumerate(poles)],
        "arena": arena,
    }
