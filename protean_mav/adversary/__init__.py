"""Adversaries who watch the vehicle and aim at it (pure library, no I/O)."""
