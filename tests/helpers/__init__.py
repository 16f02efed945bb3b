"""Helpers shared by the tests: independent oracles and random states (``tests/`` is on pytest's pythonpath)."""
