"""Getting a Ray for a sweep: a fresh local one, or a cluster joined at ``--address``.

Failures are ``SweepError``s raised before the sweep writes anything (exit 2)."""

from __future__ import annotations

import socket

import ray

from app.sweeps.cores import default_workers
from app.sweeps.errors import SweepError

_PROBE_S = 5.0
_START_HINT = "start one with `ray start --head`, or leave out --address for a local Ray"


def _probe(address: str) -> None:
    """A HOST:PORT nobody answers at makes ray.init retry for minutes; fail in seconds."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise SweepError(f"--address {address}: give auto or HOST:PORT (the head node's GCS port, 6379 by default)")
    try:
        socket.create_connection((host, int(port)), timeout=_PROBE_S).close()
    except OSError as exc:
        raise SweepError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc})",
                         _START_HINT) from None


def connect(workers: int | None, address: str | None) -> None:
    """Start a local Ray with ``workers`` CPUs [one per core], or join the cluster at ``address``."""
    if address not in (None, "auto"):
        _probe(address)
    # Trials write their output to their run folders; Ray's own would garble the progress bar.
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": "WARNING"}
    try:
        if address is None:  # "local": a fresh instance even if RAY_ADDRESS or a `ray start` says otherwise
            ray.init(address="local", num_cpus=workers or default_workers(), **quiet)
        else:
            ray.init(address=address, **quiet)
    except (ConnectionError, ValueError, RuntimeError) as exc:  # AuthenticationError is a ConnectionError
        reason = str(exc).splitlines()[0]
        if address is None:
            raise SweepError(f"--backend ray: cannot start a local Ray: {reason}") from None
        raise SweepError(f"--address {address}: cannot join the Ray cluster: {reason}", _START_HINT) from None
