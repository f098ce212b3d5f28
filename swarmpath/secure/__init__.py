"""A secured bus: certificates and per-role Zenoh configs (``swarmpath secure init``) and the access rules."""
