"""Training in this process for ``--no-ui``: each run recorded (``app.recording``: the store,
JSON lines, TensorBoard), with a Rich progress bar and a summary on the terminal."""

from __future__ import annotations

import sys
import time
from collections import deque
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, ProgressColumn, Task, TextColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text

from app.recording import RunRecorder, checkpoint_ahead_of_the_store, starting_over
from app.signals import graceful_stop
from app.stats import ROLLING_WINDOW
from app.store import RunStore, StoreError
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Event, Finished, RunStarted


class _StepsPerSecond(ProgressColumn):
    def render(self, task: Task) -> Text:
        sps = task.fields.get("sps")
        return Text(f"{sps:,.0f} steps/s" if sps else "- steps/s", style="cyan")


class RunSummary:
    """Running totals every headless view shows: progress, returns, evaluations."""

    def __init__(self) -> None:
        self.started = time.perf_counter()
        self.episode = self.step = 0
        self.returns: deque[float] = deque(maxlen=ROLLING_WINDOW)
        self.distances: deque[float] = deque(maxlen=ROLLING_WINDOW)
        self.last_eval: Eval | None = None
        self.best_eval: float | None = None
        self.finished: Finished | None = None
        self.run_started: RunStarted | None = None

    def __call__(self, event: Event) -> None:
        if isinstance(event, RunStarted):
            self.run_started = event
        elif isinstance(event, Episode):
            self.episode, self.step = event.episode, event.step
            self.returns.append(event.return_)
            if event.distance is not None:
                self.distances.append(event.distance)
        elif isinstance(event, Eval):
            self.last_eval = event
            self.best_eval = max(self.best_eval or event.mean_return, event.mean_return)
        elif isinstance(event, Finished):
            self.finished = event
            self.step, self.episode = event.step, event.episode

    @property
    def rolling_return(self) -> float | None:
        return sum(self.returns) / len(self.returns) if self.returns else None

    @property
    def steps_per_second(self) -> float:
        return self.step / max(time.perf_counter() - self.started, 1e-9)


class ProgressBar:
    """A Rich progress bar over the run's budget (episodes or steps), on ``console``."""

    def __init__(self, console: Console, summary: RunSummary):
        self.summary = summary
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[position]}"),
            _StepsPerSecond(),
            TextColumn("return {task.fields[last]} (avg10 {task.fields[rolling]})"),
            TimeRemainingColumn(),
            console=console,
            transient=False,
        )
        self.task = None
        self.by_episodes = False

    def __call__(self, event: Event) -> None:
        s = self.summary
        if isinstance(event, RunStarted):
            self.by_episodes = event.total_steps is None
            total = event.total_episodes if self.by_episodes else event.total_steps
            self.task = self.progress.add_task(event.env_id, total=total, position="", last="-",
                                               rolling="-", sps=None)
            self.progress.start()
            return
        if self.task is None:
            return
        if isinstance(event, Episode):
            self.progress.update(
                self.task,
                completed=s.episode if self.by_episodes else s.step,
                position=f"ep {s.episode:,} · step {s.step:,}",
                last=f"{event.return_:,.1f}",
                rolling=f"{s.rolling_return:,.1f}",
                sps=s.steps_per_second,
            )
        elif isinstance(event, Finished):
            if event.status == "finished":
                self.progress.update(self.task, completed=self.progress.tasks[0].total)
            self.progress.stop()


def summary_table(run_id: str, summary: RunSummary) -> Table:
    table = Table(title=f"run {run_id}", show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    fin = summary.finished
    status = fin.status if fin else "unknown"
    colour = {"finished": "green", "interrupted": "yellow", "failed": "red"}.get(status, "white")
    table.add_row("status", f"[{colour}]{status}[/]" + (f": {fin.message}" if fin and fin.message else ""))
    if summary.run_started:
        table.add_row("env", summary.run_started.env_id)
        table.add_row("strategy", summary.run_started.strategy)
    table.add_row("episodes / steps", f"{summary.episode:,} / {summary.step:,}")
    table.add_row("wall time", f"{time.perf_counter() - summary.started:,.1f} s")
    table.add_row("steps/s", f"{summary.steps_per_second:,.0f}")
    if summary.rolling_return is not None:
        table.add_row(f"return (last {len(summary.returns)})", f"{summary.rolling_return:,.1f}")
    if summary.distances:
        mean = sum(summary.distances) / len(summary.distances)
        table.add_row(f"distance (last {len(summary.distances)})", f"{mean:,.2f}")
    if summary.last_eval:
        e = summary.last_eval
        table.add_row("final eval", f"{e.mean_return:,.1f} ± {e.std_return:,.1f} ({len(e.returns)} episodes)")
        table.add_row("best eval", f"{summary.best_eval:,.1f}")
        table.add_row("Q estimate / observed", f"{e.q_estimate:,.1f} / {e.discounted_return:,.1f}")
    return table


def record_members(store: "RunStore", run_ids: list[str], events, *, json_out: bool,
          tensorboard: Path | bool = True) -> tuple[str, float | None]:
    """Feed the events of one run, or of a population's runs, to a recorder per run (the
    store, JSON lines on stdout given ``json_out``, TensorBoard as ``tensorboard`` says) and to
    the terminal views; Ctrl-C as app.signals says.
    ``events(stop)`` yields (member index, event). Returns the worst member status and the
    lowest final evaluation's mean return."""
    from ddpg.run.process import prepare_training_process

    prepare_training_process(len(run_ids))  # this process only trains
    err = Console(stderr=True)
    summaries = [RunSummary() for _ in run_ids]
    recorders = [RunRecorder(store, run_id, tensorboard=tensorboard, json_out=sys.stdout if json_out else None)
                 for run_id in run_ids]
    members = [[recorder, summary] for recorder, summary in zip(recorders, summaries)]
    members[0].append(ProgressBar(err, summaries[0]))

    def finish_unfinished(status: str, message: str) -> None:
        for sinks, summary in zip(members, summaries):
            if summary.finished is None:
                for sink in sinks:
                    sink(Finished(status, summary.step, summary.episode, message))

    with graceful_stop() as stop:
        try:
            for k, event in events(stop):
                for sink in members[k]:
                    sink(event)
        except KeyboardInterrupt:
            finish_unfinished("interrupted", "aborted by a second interrupt; the last checkpoint is kept")
        except Exception as exc:  # the trainer could not even start (env, memory, disk)
            finish_unfinished("failed", f"{type(exc).__name__}: {exc}")
        finally:
            for recorder in recorders:
                recorder.close()
    out = err if json_out else Console()
    for run_id, summary in zip(run_ids, summaries):
        out.print(summary_table(run_id, summary))
    order = {"failed": 0, "interrupted": 1, "finished": 2}
    status = min((s.finished.status if s.finished else "failed" for s in summaries), key=order.get)
    finals = [s.last_eval.mean_return for s in summaries if s.last_eval]
    return status, min(finals) if finals else None


def as_one_member(events):
    """A single run's event iterator factory as record_members() takes it: (0, event) pairs."""
    return lambda stop: ((0, event) for event in events(stop))


def run_headless(config: RunConfig, runs_dir: Path, *, json_out: bool,
                 tensorboard: Path | bool = True) -> tuple[str, float | None]:
    """Start a new run in this process. Raises StoreError when the runs dir is unusable."""
    from ddpg.run.trainer import train

    with RunStore(runs_dir) as store:
        run_id = store.create_run(config)
        checkpoints = store.make_run_dir(run_id)
        return record_members(store, [run_id],
                              as_one_member(lambda stop: train(config, should_stop=stop, checkpoint_dir=checkpoints)),
                              json_out=json_out, tensorboard=tensorboard)


def resume_headless(run_id: str, runs_dir: Path, *, json_out: bool,
                    tensorboard: Path | bool = True) -> tuple[str, float | None]:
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
        return record_members(store, [run_id], as_one_member(trainer.run), json_out=json_out, tensorboard=tensorboard)


def run_population_headless(configs: list[RunConfig], runs_dir: Path, *, json_out: bool,
                            tensorboard: Path | bool = True) -> tuple[str, float | None]:
    """K runs trained together (``ddpg.run.population``), each its own run in the store; the
    progress bar follows the first."""
    from ddpg.run.population import train_population

    with RunStore(runs_dir) as store:
        run_ids = [store.create_run(c) for c in configs]
        dirs = [store.make_run_dir(r) for r in run_ids]
        return record_members(store, run_ids,
                              lambda stop: train_population(configs, should_stop=stop, checkpoint_dirs=dirs),
                              json_out=json_out, tensorboard=tensorboard)
