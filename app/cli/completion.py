"""Shell completion of the ids the run store holds."""

from __future__ import annotations

import sqlite3

import typer

from app.cli.options import runs_dir_option


def _store_rows(ctx: typer.Context, query: str) -> list[tuple]:
    """Rows of the store that the command's ``--runs-dir`` (or its default) names, read through
    the read-only connection; none where there is no store or no such table yet."""
    from app.store import StoreError
    from app.sweeps.read_only_store import ReadOnlyStore

    try:
        with ReadOnlyStore(runs_dir_option(ctx.params.get("runs_dir"))) as reader:
            return [tuple(row) for row in reader.db.execute(query)]
    except (StoreError, sqlite3.Error):
        return []


def complete_run_ids(ctx: typer.Context) -> list[tuple[str, str]]:
    """Shell completion: the store's run ids, each described by status, env and strategy."""
    return _store_rows(ctx, "SELECT run_id, status || ' ' || env_id || ' ' || strategy FROM runs ORDER BY created_at")


def complete_sweep_ids(ctx: typer.Context) -> list[tuple[str, str]]:
    """Shell completion: the store's sweep ids, each described by its grid."""
    return _store_rows(ctx, "SELECT sweep_id, grid FROM sweeps ORDER BY created_at")


def complete_study_ids(ctx: typer.Context) -> list[tuple[str, str]]:
    """Shell completion: the store's study ids, each described by its space and status."""
    return _store_rows(ctx, "SELECT study_id, space || ' ' || status FROM studies ORDER BY created_at")


def complete_compare_targets(ctx: typer.Context) -> list[tuple[str, str]]:
    return complete_sweep_ids(ctx) + complete_run_ids(ctx)
