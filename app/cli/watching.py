"""``sweeps --watch`` and ``studies --watch``: list them, print one, or follow one in the dashboard."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from app.cli.exits import fail
from app.cli.options import interactive, runs_dir_option


def list_or_watch(names: tuple[str, str], runs_dir: Optional[Path], watch: Optional[str], json_out: bool,
                   print_all, print_one, check_one) -> None:
    """``sweeps`` and ``studies``: list them, print one (``--watch`` without a terminal or with
    ``--json``), or open the dashboard on one once the store is known to hold it."""
    from app.store import StoreError

    kind, kinds = names
    root = runs_dir_option(runs_dir)
    headless = json_out or not interactive()
    try:
        if watch is None:
            print_all(root, json_out=json_out)
        elif headless:
            print_one(root, watch, json_out=json_out)
        else:
            check_one(root, watch)
    except StoreError as exc:
        fail(f"cannot read the {kinds}" if watch is None else f"cannot watch the {kind}", [str(exc)])
    if watch is not None and not headless:
        from app.tui.app import make_app

        make_app(root, **{kind: watch}).run()
