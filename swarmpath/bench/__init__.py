"""Measuring the live stack: ``swarmpath bench`` (latency, losses and CPU by swarm size), the page client it
watches the dashboard with, and the busy-workstation loads and campaign (``make load``)."""
