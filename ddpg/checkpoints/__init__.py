"""Checkpoints: what a run saves and loads, atomically, without pickle."""
