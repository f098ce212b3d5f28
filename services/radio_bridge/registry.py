"""The backends ``swarmpath-radio --backend NAME`` can fly: name -> factory (``backend.BackendFactory``)."""

from __future__ import annotations

from services.radio_bridge.backend import BackendFactory
from services.radio_bridge.cflib_backend import make_cflib_backend
from services.radio_bridge.sim_backend import make_sim_backend

BACKENDS: dict[str, BackendFactory] = {"sim": make_sim_backend, "cflib": make_cflib_backend}
