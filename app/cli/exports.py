"""``export``: runs' rows as CSV, or one run's policy as a file for use outside the project."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from app.cli.completion import complete_run_ids
from app.cli.exits import EXIT_FAILED, err, fail
from app.cli.ids import full_ids
from app.cli.options import RUNS_DIR, choice_enum, choices, open_store
from app.cli.root import app
from app.cli.run_policies import POLICY_HELP, PolicyChoice, env_checked_or_fail, policy_file, stored_config_or_fail
from ddpg.checkpoints.names import EXPORT_FORMATS

ExportFormat = choice_enum("ExportFormat", EXPORT_FORMATS)


@app.command()
def export(
    run_ids: list[str] = typer.Argument(..., metavar="RUN_ID", autocompletion=complete_run_ids,
                                        help="One or more run ids (one with --out)."),
    csv_path: Optional[Path] = typer.Option(None, "--csv", metavar="FILE",
                                            help="Write the runs' per-episode rows as CSV ('-' for stdout)."),
    evals: bool = typer.Option(False, "--evals", help="With --csv: the evaluation rows instead of episodes."),
    out: Optional[Path] = typer.Option(None, "--out", metavar="FILE",
                                       help="Write the run's policy: raw observations in, actions in the env's "
                                            "bounds out."),
    policy: Optional[PolicyChoice] = typer.Option(None, "--policy", metavar=choices(PolicyChoice),
                                                  help="With --out: " + POLICY_HELP + " [best]"),
    fmt: Optional[ExportFormat] = typer.Option(None, "--format", metavar=choices(ExportFormat),
                                               help="With --out: TorchScript (runs with torch alone) or ONNX "
                                                    "(the onnx extra) [onnx for a .onnx FILE, else torchscript]."),
    runs_dir: Optional[Path] = RUNS_DIR,
) -> None:
    """Export runs' per-episode (or evaluation) rows as CSV, or a run's policy as TorchScript or ONNX."""
    run_ids = full_ids(runs_dir, "run", run_ids)
    given = {name for name, value in (("--csv", csv_path), ("--out", out)) if value is not None}
    if len(given) != 1:
        fail("invalid options", ["give --csv FILE (the runs' rows) or --out FILE (a run's policy)"
                                 + ("; not both" if given else "")])
    if csv_path is not None:
        policy_flags = [flag for flag, value in (("--policy", policy), ("--format", fmt)) if value is not None]
        if policy_flags:
            fail("invalid options", [f"{', '.join(policy_flags)}: only with --out FILE"])
        _export_rows(run_ids, csv_path, evals, runs_dir)
        return
    if evals:
        fail("invalid options", ["--evals: only with --csv FILE"])
    if len(run_ids) != 1:
        fail("invalid options", [f"--out takes one run's policy; {len(run_ids)} run ids were given"])
    if str(out) == "-":
        fail("invalid options", ["--out -: a policy file is binary; give a file name"])
    chosen = fmt.value if fmt is not None else ("onnx" if out.suffix == ".onnx" else "torchscript")
    _export_policy(run_ids[0], policy.value if policy else "best", out, chosen, runs_dir)


def _export_rows(run_ids: list[str], csv_path: Path, evals: bool, runs_dir: Optional[Path]) -> None:
    from app.store import StoreError, export_csv
    from ddpg.checkpoints.atomic import atomic_write

    with open_store(runs_dir) as store:
        try:
            if str(csv_path) == "-":
                export_csv(store, run_ids, sys.stdout, evals=evals)
                return
            with atomic_write(csv_path, "w", newline="", encoding="utf-8") as f:
                count = export_csv(store, run_ids, f, evals=evals)  # checks every id first
        except StoreError as exc:
            fail("cannot export", [str(exc)])
    err.print(f"wrote {count:,} rows to {csv_path}")


def _export_policy(run_id: str, policy: str, out: Path, fmt: str, runs_dir: Optional[Path]) -> None:
    path, config_json, provenance_json = policy_file(runs_dir, run_id, policy, "export")
    env_id = stored_config_or_fail(config_json, "export").env.id
    from ddpg.checkpoints import export as exporting  # torch: only once the input is valid
    from ddpg.checkpoints.names import CheckpointError
    from ddpg.checkpoints.policy_files import read_policy

    if fmt == "onnx" and not exporting.onnx_available():
        fail("cannot export", ["--format onnx needs onnx and onnxscript: pip install 'ddpg-tui[onnx]'"])
    env_checked_or_fail(env_id, "export")
    try:
        state, info = read_policy(path)
        metadata = exporting.export_metadata(info, policy, exporting.env_spaces(env_id),
                                             json.loads(provenance_json) if provenance_json else {})
        exporting.export_policy(exporting.scaled_actor(state, info, metadata), info.obs_dim, out, fmt)
    except (CheckpointError, RuntimeError) as exc:  # RuntimeError: weights that do not fit the recorded shape
        fail("cannot export: damaged policy file", [str(exc).splitlines()[0]], code=EXIT_FAILED)
    except OSError as exc:
        fail("cannot write the policy", [str(exc)], code=EXIT_FAILED)
    err.print(f"wrote {run_id}'s {policy} policy (step {info.step:,}) to {out} as {fmt}; load it with "
              + ("torch.jit.load or " if fmt == "torchscript" else "onnxruntime or ") + "ddpg.load_policy",
              markup=False)
