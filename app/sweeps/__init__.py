"""Sweeps: a grid's trials run on a local process pool or on Ray Tune, and read back."""
