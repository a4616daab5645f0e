"""Studies: ``ddpg-tui tune`` searches a space with Optuna, each trial a few seeded runs on the
sweeps' process pool; the driver is the run store's only writer."""
