"""The training process's side (spawned by ``app.training_process``): train, and put every event on
the parent's queue.

The child waits on ``running`` between two events, so a pause takes effect at the next
event the trainer yields (an episode end or a loss report), and the trainer checks
``stop`` at every episode end. The entry points are module-level functions, as the spawn
start method needs.
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import sys
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path

from app.run_lock import hold_run_lock
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Event, Finished, Update

_ORPHAN_CHECK_S = 0.5
LOG_NAME = "train.log"  # the child's stdout and stderr, in the run's folder


def redirect_output(log_path: str | None) -> None:
    """Warnings or tracebacks from the child must not scribble over the dashboard."""
    target = os.open(log_path or os.devnull, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(target, 1)
    os.dup2(target, 2)
    os.close(target)
    sys.stdout = open(1, "w", buffering=1, closefd=False)
    sys.stderr = open(2, "w", buffering=1, closefd=False)
    faulthandler.enable(sys.stderr)  # a segfault in torch or box2d leaves a trace in the log


def child_main(config_json: str, events, running, stop, log_path: str | None, parent_pid: int,
               checkpoint_dir: str | None = None) -> None:
    """Entry point of the training process; runs the trainer and puts every event on ``events``."""
    _child(config_json, events, running, stop, log_path, parent_pid, checkpoint_dir, resume=False)


def child_resume_main(config_json: str, events, running, stop, log_path: str | None, parent_pid: int,
                      checkpoint_dir: str | None = None) -> None:
    """Like ``child_main``, but continues from the checkpoint in ``checkpoint_dir`` if there
    is one (its first event, RunStarted, tells where the run starts again)."""
    _child(config_json, events, running, stop, log_path, parent_pid, checkpoint_dir, resume=True)


def _child(config_json: str, events, running, stop, log_path: str | None, parent_pid: int,
           checkpoint_dir: str | None, resume: bool) -> None:
    def stream() -> Iterator[tuple[int, Event]]:
        from ddpg.run.trainer import resume_or_train, train

        config = RunConfig.model_validate_json(config_json)
        checkpoints = Path(checkpoint_dir) if checkpoint_dir else None
        if checkpoints is not None:  # an orphan of a killed driver may still be finishing here
            hold_run_lock(checkpoints)
        if resume and checkpoints is not None:
            run = resume_or_train(config, checkpoints, should_stop=stop.is_set)
        else:
            run = train(config, should_stop=stop.is_set, checkpoint_dir=checkpoints)
        return ((0, event) for event in run)

    _serve(stream, 1, events, running, log_path, parent_pid, tagged=False)


def child_population_main(configs_json: str, events, running, stop, log_path: str | None, parent_pid: int,
                          checkpoint_dirs_json: str) -> None:
    """Fresh runs trained as one population (a sweep's pack of trials): puts (member, event)
    pairs on ``events``; every member ends with its own Finished."""
    configs_json = json.loads(configs_json)

    def stream() -> Iterator[tuple[int, Event]]:
        from ddpg.run.population import train_population

        configs = [RunConfig.model_validate_json(c) for c in configs_json]
        checkpoint_dirs = [Path(d) for d in json.loads(checkpoint_dirs_json)]
        for run_dir in checkpoint_dirs:
            hold_run_lock(run_dir)
        return train_population(configs, should_stop=stop.is_set, checkpoint_dirs=checkpoint_dirs)

    _serve(stream, len(configs_json), events, running, log_path, parent_pid, tagged=True)


def _serve(stream: Callable[[], Iterator[tuple[int, Event]]], members: int, events, running,
           log_path: str | None, parent_pid: int, tagged: bool) -> None:
    """Put every (member, event) of ``stream()`` on ``events`` (bare events unless
    ``tagged``), waiting out pauses, until every member has finished or the parent is gone.
    A failure outside the trainer (start-up, transport) ends each open member as failed."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C belongs to the dashboard, which stops us
    redirect_output(log_path)
    put = (lambda k, event: events.put((k, event))) if tagged else (lambda k, event: events.put(event))
    where = {k: (0, 0) for k in range(members)}  # members not finished: (step, episode)
    try:
        from ddpg.run.process import prepare_training_process  # torch: only in the child

        prepare_training_process(members)
        for k, event in stream():
            where[k] = position(event, *where[k])
            put(k, event)
            if isinstance(event, Finished):
                del where[k]
                if not where:
                    return
            if not _go_on(running, parent_pid):
                return
    except BaseException as exc:  # the trainer reports its own errors; this is start-up and transport
        traceback.print_exc()
        for k, (step, episode) in where.items():
            put(k, Finished("failed", step, episode, f"{type(exc).__name__}: {exc}"))


def position(event: Event, step: int, episode: int) -> tuple[int, int]:
    """(step, episode) of a run after ``event``, given where it was before."""
    if isinstance(event, (Episode, Eval)):
        return event.step, event.episode
    if isinstance(event, Update):
        return event.step, episode
    return step, episode


def _go_on(running, parent_pid: int) -> bool:
    """Wait out a pause; False once orphaned (nobody would record what we produce)."""
    while not running.wait(_ORPHAN_CHECK_S):
        if os.getppid() != parent_pid:
            return False
    return os.getppid() == parent_pid
