"""Training in this process for ``--no-ui``: each run recorded (``app.recording``: the store,
JSON lines, TensorBoard), with its progress on stderr (a Rich bar on a terminal, plain lines
otherwise) and a summary of the whole run, as the store holds it, at the end."""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console
from rich.table import Table

from app.guarded_output import GuardedOutput, tell_now
from app.progress import ProgressBar, ProgressLines, RunSummary, progress_every_s, show_number
from app.recording import RunRecorder, checkpoint_ahead_of_the_store, starting_over
from app.signals import OUTPUT_CLOSED, StopRequest, graceful_stop
from app.stats import ROLLING_WINDOW
from app.store import RunStore, StoreError
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Finished

FIRST_SIGNAL = "ddpg-tui: stopping after this episode, checkpointing… (Ctrl-C again stops at once)"
SECOND_SIGNAL = "ddpg-tui: stopping now: the episode under way is dropped, the last checkpoint is kept"
OUTPUT_CLOSED_MESSAGE = "stopped because its output was closed"


def summary_table(store: RunStore, run_id: str, summary: RunSummary) -> Table:
    """The whole run as the store holds it (a resumed run's earlier episodes too); the time
    and the rate are this process's."""
    run = store.get_run(run_id)
    table = Table(title=f"run {run_id}", show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    colour = {"finished": "green", "interrupted": "yellow", "failed": "red"}.get(run.status, "white")
    table.add_row("status", f"[{colour}]{run.status}[/]" + (f": {run.message}" if run.message else ""))
    table.add_row("env", run.env_id)
    table.add_row("strategy", run.strategy)
    table.add_row("episodes / steps", f"{run.episodes:,} / {run.steps:,}")
    here = ""
    if summary.resumed:
        start = summary.run_started
        table.add_row("resumed from", f"episode {start.start_episode:,} · step {start.start_step:,}")
        here = " (since the resume)"
    table.add_row(f"wall time{here}", f"{summary.wall_time:,.1f} s")
    table.add_row(f"steps/s{here}", show_number(summary.steps_per_second, 0))
    returns = store.episode_columns([run_id], "return")[run_id][-ROLLING_WINDOW:]
    if returns:
        table.add_row(f"return (last {len(returns)})", show_number(sum(returns) / len(returns)))
    distances = [d for d in store.episode_columns([run_id], "distance")[run_id][-ROLLING_WINDOW:] if d is not None]
    if distances:
        table.add_row(f"distance (last {len(distances)})", show_number(sum(distances) / len(distances), 2))
    evals = store.evals(run_id)
    if evals:
        e = evals[-1]
        episodes = len(json.loads(e["returns_json"]))
        table.add_row("last eval", f"{show_number(e['mean_return'])} ± {show_number(e['std_return'])} "
                                   f"({episodes} episodes, step {e['step']:,})")
        at = f" (step {run.best_step:,})" if run.best_step is not None else ""
        table.add_row("best eval", show_number(run.best_eval) + at)
        table.add_row("Q estimate / observed", f"{show_number(e['q_estimate'])} / {show_number(e['discounted_return'])}")
    for policy, row in sorted(store.final_evals(run_id).items(), key=lambda item: item[0] != "final"):
        # The scores to report: each kept policy on fresh episodes (train.final_eval_episodes).
        table.add_row(f"{policy} policy", f"{show_number(row['mean_return'])} [{show_number(row['low'])}, "
                                          f"{show_number(row['high'])}] ({row['episodes']} fresh episodes, "
                                          f"step {row['step']:,})")
    return table


def record_members(store: "RunStore", run_ids: list[str], events, *, json_out: bool,
                   tensorboard: Path | bool = True, warmup_steps: int = 0, quiet: bool = False,
                   resume_args: Sequence[str] = ()) -> tuple[str, float | None]:
    """Feed the events of one run, or of a population's runs, to a recorder per run (the
    store, JSON lines on stdout given ``json_out``, TensorBoard as ``tensorboard`` says) and,
    unless ``quiet``, to the progress view of the first. Ctrl-C as app.signals says, told on
    stderr, and a stopped run's ``ddpg-tui resume`` command (with ``resume_args``) at the end.
    ``events(stop)`` yields (member index, event). Returns the worst member status (OUTPUT_CLOSED
    where a reader of the output went away) and the lowest last evaluation's mean return."""
    from ddpg.run.process import prepare_training_process

    prepare_training_process(len(run_ids))  # this process only trains
    stop = StopRequest(on_first=lambda: tell_now(FIRST_SIGNAL), on_second=lambda: tell_now(SECOND_SIGNAL))
    stdout, stderr = GuardedOutput(sys.stdout, stop), GuardedOutput(sys.stderr, stop)
    summaries = [RunSummary() for _ in run_ids]
    recorders = [RunRecorder(store, run_id, tensorboard=tensorboard, json_out=stdout if json_out else None)
                 for run_id in run_ids]
    members = [[recorder, summary] for recorder, summary in zip(recorders, summaries)]
    err = Console(file=stderr)
    if not quiet:
        members[0].append(ProgressBar(err, summaries[0], warmup_steps) if err.is_terminal
                          else ProgressLines(stderr, summaries[0], warmup_steps, progress_every_s()))

    def finish_unfinished(status: str, message: str) -> None:
        for sinks, summary in zip(members, summaries):
            if summary.finished is None:
                for sink in sinks:
                    sink(Finished(status, summary.step, summary.episode, message))

    with graceful_stop(stop):
        try:
            for k, event in events(stop):
                if isinstance(event, Finished) and event.status == "interrupted" and stop.output_closed:
                    event = dataclasses.replace(event, message=OUTPUT_CLOSED_MESSAGE)
                for sink in members[k]:
                    sink(event)
        except KeyboardInterrupt:
            finish_unfinished("interrupted", "aborted by a second interrupt; the last checkpoint is kept")
        except Exception as exc:  # the trainer could not even start (env, memory, disk)
            finish_unfinished("failed", f"{type(exc).__name__}: {exc}")
        finally:
            for recorder in recorders:
                recorder.close()
    out = err if json_out else Console(file=stdout)
    for run_id, summary in zip(run_ids, summaries):
        out.print(summary_table(store, run_id, summary))
    runs = [store.get_run(run_id) for run_id in run_ids]
    for run in runs:
        if run.status == "interrupted":
            stderr.write(f"{run.run_id}: interrupted at episode {run.episodes:,}; to go on: "
                         f"{shlex.join(['ddpg-tui', 'resume', run.run_id, *resume_args])}\n")
    stderr.flush()
    order = {"failed": 0, "interrupted": 1, "finished": 2}
    status = min((s.finished.status if s.finished else "failed" for s in summaries), key=order.get)
    if stop.output_closed and status != "failed":
        status = OUTPUT_CLOSED
    finals = [run.final_eval for run in runs if run.final_eval is not None]
    return status, min(finals) if finals else None


def as_one_member(events):
    """A single run's event iterator factory as record_members() takes it: (0, event) pairs."""
    return lambda stop: ((0, event) for event in events(stop))


def run_headless(config: RunConfig, runs_dir: Path, **output) -> tuple[str, float | None]:
    """Start a new run in this process; ``output``: record_members' keywords (json_out, ...).
    Raises StoreError when the runs dir is unusable."""
    from ddpg.run.trainer import train

    with RunStore(runs_dir) as store:
        run_id = store.create_run(config)
        checkpoints = store.make_run_dir(run_id)
        return record_members(store, [run_id],
                              as_one_member(lambda stop: train(config, should_stop=stop, checkpoint_dir=checkpoints)),
                              warmup_steps=config.train.warmup_steps, **output)


def resume_headless(run_id: str, runs_dir: Path, **output) -> tuple[str, float | None]:
    """Continue a stopped or crashed run from its last checkpoint (or from the start if it
    crashed before its first). Raises StoreError or CheckpointError before any row changes."""
    from ddpg.checkpoints.files import LATEST, load_checkpoint
    from ddpg.checkpoints.names import has_checkpoint
    from ddpg.run.trainer import Trainer

    with RunStore(runs_dir, create=False) as store:
        run = store.get_run(run_id)
        if run.status == "finished":
            raise StoreError(f"run {run_id} already finished; nothing to resume")
        checkpoints = store.run_dir(run_id)
        if has_checkpoint(checkpoints):
            config, meta, tensors = load_checkpoint(checkpoints / LATEST)
            if checkpoint_ahead_of_the_store(store, run_id, int(meta["episode"])):
                Console(stderr=True).print(starting_over(run_id), markup=False)
                trainer = Trainer(config, checkpoints)
            else:
                trainer = Trainer.restored(config, meta, tensors, checkpoints)
            del tensors  # a copy of the buffer as large as it: not held while the run goes on
        else:
            trainer = Trainer(RunConfig.model_validate_json(run.config_json), checkpoints)
        return record_members(store, [run_id], as_one_member(trainer.run),
                              warmup_steps=trainer.config.train.warmup_steps, **output)


def run_population_headless(configs: list[RunConfig], runs_dir: Path, **output) -> tuple[str, float | None]:
    """K runs trained together (``ddpg.run.population``), each its own run in the store; the
    progress follows the first."""
    from ddpg.run.population import train_population

    with RunStore(runs_dir) as store:
        run_ids = [store.create_run(c) for c in configs]
        dirs = [store.make_run_dir(r) for r in run_ids]
        return record_members(store, run_ids,
                              lambda stop: train_population(configs, should_stop=stop, checkpoint_dirs=dirs),
                              warmup_steps=configs[0].train.warmup_steps, **output)
