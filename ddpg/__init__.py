"""DDPG (Lillicrap et al. 2015) with pluggable replay-buffer sampling strategies."""

__version__ = "0.1.0"
