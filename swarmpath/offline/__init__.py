"""Flying without a bus: the deterministic offline runner (virtual clock), its process pool and recorder,
``swarmpath experiment`` and ``swarmpath sweep``. Imports nothing live (import-linter keeps it so)."""
