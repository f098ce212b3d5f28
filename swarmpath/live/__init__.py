"""The live run: ``swarmpath run`` and its console, the processes and router it starts, the mission watch's
commands and status queries, and the preflight ``check``."""
