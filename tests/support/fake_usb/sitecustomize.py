"""Put on ``PYTHONPATH`` of a process (with ``$SWARMPATH_FAKE_CRAZYRADIO`` set) to give it fake Crazyradio
dongles at pyusb's seam before anything imports cflib (tests/support/fake_crazyradio.py)."""

import importlib.util
import os
from pathlib import Path

if os.environ.get("SWARMPATH_FAKE_CRAZYRADIO"):
    _path = Path(__file__).resolve().parent.parent / "fake_crazyradio.py"
    _spec = importlib.util.spec_from_file_location("fake_crazyradio", _path)
    assert _spec is not None and _spec.loader is not None
    _module = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(_module)
