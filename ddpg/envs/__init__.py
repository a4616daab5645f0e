"""Environments: gymnasium creation, the continuous-action check, seeding, and the headless GL platform."""
