"""What a checkpoint is called and the errors its reading and writing raise, without torch:
the CLI checks a run's checkpoint and names its failures before it loads anything heavy."""

LATEST = "latest.pt"


class CheckpointError(Exception):
    """A checkpoint that is missing, damaged or not ours; the message is for the user."""


class CheckpointWriteError(OSError):
    """A checkpoint could not be written (full disk, quota, file size limit); the previous
    checkpoint is untouched."""
