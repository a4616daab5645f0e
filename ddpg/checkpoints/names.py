"""What a checkpoint is called and the errors its reading and writing raise, without torch:
the CLI checks a run's checkpoint and names its failures before it loads anything heavy."""

from pathlib import Path

LATEST = "latest.pt"
BEST, FINAL = "best_policy.pt", "final_policy.pt"  # a run's policies beside its checkpoint
POLICIES = {"best": BEST, "final": FINAL}
EXPORT_FORMATS = ("torchscript", "onnx")  # what ``ddpg-tui export --out`` writes (checkpoints.export)


def has_checkpoint(run_dir: Path) -> bool:
    """Whether a run's folder holds a checkpoint to continue from: what decides, everywhere,
    whether a run resumes or starts fresh."""
    return (Path(run_dir) / LATEST).exists()


class CheckpointError(Exception):
    """A checkpoint that is missing, damaged or not ours; the message is for the user."""


class CheckpointWriteError(OSError):
    """A checkpoint could not be written (full disk, quota, file size limit); the previous
    checkpoint is untouched."""
