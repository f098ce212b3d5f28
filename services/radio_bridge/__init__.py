"""Crazyradio bridge: backends (``sim_backend`` for now) behind one node that speaks Zenoh."""
