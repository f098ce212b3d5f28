"""The ``swarmpath`` umbrella command: router, run, and every service."""
