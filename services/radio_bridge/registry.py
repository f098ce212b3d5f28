"""The backends ``swarmpath-radio --backend NAME`` can fly: name -> where its factory is
(``backend.BackendFactory``), imported only when chosen (so the names cost nothing to list: ``swarmpath run``
builds its ``--backend`` choices from them without importing cflib)."""

from __future__ import annotations

import importlib

from services.radio_bridge.backend import BackendFactory

BACKENDS: dict[str, tuple[str, str]] = {
    "sim": ("services.radio_bridge.sim_backend", "make_sim_backend"),
    "cflib": ("services.radio_bridge.cflib_backend", "make_cflib_backend"),
}


def backend_factory(name: str) -> BackendFactory:
    """The factory of backend ``name`` (one of ``BACKENDS``)."""
    module, factory = BACKENDS[name]
    return getattr(importlib.import_module(module), factory)
