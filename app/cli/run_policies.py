"""A stored run's policy file and config, found without writing the store: what ``eval`` and
``export`` act on, and the messages that say what exists when the asked-for one does not."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from pydantic import ValidationError

from app.cli.exits import fail
from app.cli.options import choice_enum, runs_dir_option
from ddpg.checkpoints.names import POLICIES
from ddpg.configuration.presets import describe_errors

PolicyChoice = choice_enum("PolicyChoice", tuple(POLICIES))
POLICY_HELP = ("best_policy.pt (the best periodic evaluation's actor) or final_policy.pt (the actor at the "
               "run's end).")


def policy_file(runs_dir: Optional[Path], run_id: str, policy: str, verb: str) -> tuple[Path, str, str | None]:
    """The run's policy file, its stored config and its provenance JSON; exits 2 naming the
    runs or the policy files there are when the asked-for one is missing."""
    from app.store import StoreError, check_run_id
    from app.sweeps.read_only_store import ReadOnlyStore

    root = runs_dir_option(runs_dir)
    try:
        with ReadOnlyStore(root) as reader:
            row = reader.db.execute("SELECT config_json, provenance_json FROM runs WHERE run_id = ?",
                                    (check_run_id(run_id),)).fetchone()
            latest = [r[0] for r in reader.db.execute("SELECT run_id FROM runs ORDER BY created_at DESC LIMIT 3")]
    except StoreError as exc:
        fail(f"cannot {verb}", [str(exc)])
    if row is None:
        fail(f"cannot {verb}", [f"no run {run_id!r} in {root}" + (f" (latest: {', '.join(latest)})" if latest
                                                                  else " (it has no runs)")
                                + "; `ddpg-tui runs` lists them"])
    folder = root / run_id
    path = folder / POLICIES[policy]
    if not path.is_file():
        kept = [name for name in POLICIES.values() if (folder / name).is_file()]
        fail(f"cannot {verb}", [f"run {run_id} has no {POLICIES[policy]}; it has "
                                + (", ".join(kept) + f" (--policy {'final' if policy == 'best' else 'best'})" if kept
                                   else "no policy file yet (best_policy.pt comes with its first periodic "
                                        "evaluation, final_policy.pt when it finishes)")])
    return path, row[0], row[1]


def env_checked_or_fail(env_id: str, verb: str) -> None:
    """Exit 2 naming what this machine lacks to make ``env_id`` (its extra, a renderer)."""
    from ddpg.run.preflight import PreflightError, check_env

    try:
        check_env(env_id)
    except PreflightError as exc:
        fail(f"cannot {verb}", exc.lines)


def stored_config_or_fail(config_json: str, verb: str):
    from ddpg.configuration.models import stored_config

    try:
        return stored_config(config_json)
    except ValidationError as exc:
        fail(f"cannot {verb}: its stored config does not validate here", describe_errors(exc))
