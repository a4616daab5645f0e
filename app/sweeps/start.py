"""Starting and resuming sweeps, for the CLI: inputs are checked before anything is written."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.store import RunStore, StoreError
from app.sweeps.cores import default_workers
from app.sweeps.driver import Backend, drive_sweep, local_backend
from app.sweeps.errors import SweepError
from app.sweeps.records import SweepRecords
from ddpg.configuration.grids import GridError, Trial, grid_to_json, load_grid, trials


def plan(grid: str, overrides: list[dict[str, Any]], seeds: int | None, seed_start: int | None = None) -> list[Trial]:
    try:
        return trials(load_grid(grid), overrides, seeds, seed_start)
    except GridError as exc:
        raise SweepError(str(exc)) from None


def check_backend(kind: str, workers: int | None, address: str | None, population: int = 1) -> None:
    """The backend options' rules (a sweep's and a study's): SweepError naming the option."""
    if workers is not None and workers < 1:
        raise SweepError("--workers: must be at least 1")
    if kind == "local" and address is not None:
        raise SweepError("--address: only for --backend ray")
    if kind == "ray" and population > 1:
        raise SweepError("--population: packs trials on the local backend only")


def make_backend(kind: str, workers: int | None, address: str | None, population: int = 1) -> Backend:
    check_backend(kind, workers, address, population)
    if kind == "local":
        return local_backend(workers or default_workers(), population)
    from app.sweeps.ray_backend import ray_backend  # raises SweepError when Ray is not installed

    return ray_backend(workers, address)


def start_sweep(runs_dir: Path, grid: str, planned: list[Trial], backend: Backend, *,
                json_out: bool, tensorboard: Path | bool = True) -> tuple[str, dict[str, int]]:
    with RunStore(runs_dir) as store:
        sweep_id = SweepRecords(store).create(grid, grid_to_json(load_grid(grid)), planned)
        return sweep_id, drive_sweep(store, sweep_id, backend, json_out=json_out, tensorboard=tensorboard)


def resume_sweep(runs_dir: Path, sweep_id: str, backend: Backend, *, json_out: bool,
                 tensorboard: Path | bool = True) -> dict[str, int]:
    with RunStore(runs_dir, create=False) as store:
        records = SweepRecords(store)
        sweep = records.get(sweep_id)
        if sweep.status == "finished":
            raise StoreError(f"sweep {sweep_id} already finished; nothing to resume")
        return drive_sweep(store, sweep_id, backend, json_out=json_out, tensorboard=tensorboard)
