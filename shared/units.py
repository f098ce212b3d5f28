"""Units and physical constants used across the contract and the services (SI throughout)."""

from __future__ import annotations

NS_PER_S = 1_000_000_000
"""Nanoseconds per second: every ``stamp_ns`` is in ns."""
GRAVITY = 9.81
"""Standard gravity [m/s^2]."""
