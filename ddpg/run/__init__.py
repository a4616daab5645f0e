"""The run: the training loop and populations, their events, random streams, provenance and pre-run checks."""
