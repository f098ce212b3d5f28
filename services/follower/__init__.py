"""Impedance followers: ``impedance`` (the link), ``core`` (formation, obstacle links), ``node`` (Zenoh)."""
