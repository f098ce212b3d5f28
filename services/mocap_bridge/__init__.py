"""Motion-capture ingest: sources (``sim``: the simulator's truth) turned into drone poses."""
