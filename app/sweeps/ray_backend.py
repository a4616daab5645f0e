"""The Ray backend: a sweep's trials as Ray Tune trials, on a Ray this process starts or
on a cluster it joins (``--address``).

``Tuner.fit()`` runs in a background thread (``TuneFit``); the trials (``app.sweeps.ray_trial``)
put their events on a channel actor, which the driver drains and yields, so the driver stays
the run store's only writer. The channel also carries the driver's stop request back:
each trial reads it in the answer to its next event, and stops at the episode's end.
A study on Ray (``app.tuning.ray_driver``) uses the same pieces.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator

from app.store import RunStore
from app.sweeps.driver import Backend
from app.sweeps.errors import SweepError
from app.sweeps.records import TrialRow
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Event, Finished, RunStarted

try:
    import ray
    from ray import tune
    from ray.tune.progress_reporter import TrialProgressCallback
except ImportError as exc:
    raise SweepError(f"--backend ray needs Ray ({exc})", "install it with: pip install 'ddpg-tui[ray]'") from None

from app.sweeps.ray_cluster import connect
from app.sweeps.ray_trial import train_trial
from app.training_child import position

_IDLE_S = 0.1
_MAX_FAILURES = 2  # Ray retries a trial whose worker died, from its last checkpoint
_ABORT_WAIT_S = 10.0
_STOPPED_BEFORE_RETRY = ("its worker died and the sweep stopped before Ray retried it; "
                         "`ddpg-tui sweep --resume` continues it from its last checkpoint")


class Channel:
    """An actor: events from the trials, in arrival order, and the driver's stop request.

    ``key`` says whose event it is (a sweep's trial index; a study's (trial, seed)); the
    answer to each ``put`` says whether that sender is to stop at its episode's end."""

    def __init__(self):
        self.items: list[tuple[object, Event]] = []
        self.stop_requested = False

    def put(self, key, event: Event) -> bool:
        self.items.append((key, event))
        return self.halted(key)

    def drain(self) -> list[tuple[object, Event]]:
        items, self.items = self.items, []
        return items

    def halted(self, key) -> bool:
        return self.stop_requested

    def stop(self) -> None:
        self.stop_requested = True


class SilentProgress(TrialProgressCallback):
    """Tune prints trial results to stdout, where ``--json`` lines go; the progress bar is ours."""

    def on_trial_result(self, *args, **kwargs):
        pass

    def on_trial_error(self, *args, **kwargs):
        pass

    def on_trial_complete(self, *args, **kwargs):
        pass


class AbortSwitch(tune.Stopper):
    """Ends every trial at once: the driver was aborted (a second Ctrl-C) or broke."""

    def __init__(self):
        self.event = threading.Event()

    def __call__(self, trial_id, result) -> bool:
        return False

    def stop_all(self) -> bool:
        return self.event.is_set()

    def __getstate__(self):  # the Tuner pickles its run config; a lock does not pickle
        return {}

    def __setstate__(self, state):
        self.event = threading.Event()


def quiet_tune() -> None:
    # Read by Tune in this process when fit() starts: the legacy reporter, which
    # SilentProgress replaces, instead of the new one, which always prints a header; no
    # warning about snapshotting the experiment at every (tiny, pointer-only) checkpoint.
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"
    os.environ["TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S"] = "0"
    # No logger callbacks of Tune's own: the recorder writes each trial's TensorBoard events
    # into its run folder, and Tune's copy under runs/ray/ would show as a second run.
    os.environ["TUNE_DISABLE_AUTO_CALLBACK_LOGGERS"] = "1"
    # Nor about a trial that reported no result: after a stop, trials that Tune still
    # starts return at once (they stay pending in the run store).
    logging.getLogger("ray.tune.analysis.experiment_analysis").setLevel(logging.ERROR)


def last_line(error: BaseException | None) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def run_config(store: RunStore, name: str, abort: AbortSwitch) -> tune.RunConfig:
    """A Tune experiment of the driver's under ``runs/ray/NAME-TIME/``: retried trials, a
    pointer to each trial's latest checkpoint, nothing printed."""
    return tune.RunConfig(
        name=f"{name}-{time.strftime('%Y%m%d-%H%M%S')}", storage_path=str(store.runs_dir.resolve() / "ray"),
        failure_config=tune.FailureConfig(max_failures=_MAX_FAILURES),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
        stop=abort, callbacks=[SilentProgress()], verbose=0,
    )


class TuneFit:
    """``Tuner.fit()`` in a background thread, its trials' events drained from the channel."""

    def __init__(self, tuner, channel, abort: AbortSwitch):
        self.channel, self.abort = channel, abort
        self.outcome: dict = {}
        self.stopping = False  # whether the driver has asked the trials to stop
        self.thread = threading.Thread(target=self._fit, args=(tuner,), name="ray-tune-fit", daemon=True)

    def _fit(self, tuner) -> None:
        try:
            self.outcome["results"] = tuner.fit()
        except BaseException as exc:
            self.outcome["error"] = exc

    def batches(self, stop: Callable[[], bool]) -> Iterator[list[tuple[object, Event]]]:
        """The channel's items, a batch (maybe empty) per poll, until fit() has returned and
        the channel is empty; then fit()'s error, if it raised. Asks the trials to stop once
        ``stop()`` says so. Closed early (aborted, or the driver broke), it ends the trials at
        once, not at their episode ends."""
        self.thread.start()
        try:
            while True:
                if stop() and not self.stopping:
                    self.stopping = True
                    self.channel.stop.remote()
                ended = not self.thread.is_alive()  # before draining: a trial's last events precede fit's end
                items = ray.get(self.channel.drain.remote())
                yield items
                if ended and not items:
                    break
                if not items:
                    time.sleep(_IDLE_S)
            if "error" in self.outcome:
                raise self.outcome["error"]
        finally:
            if self.thread.is_alive():
                self.abort.event.set()
                self.thread.join(_ABORT_WAIT_S)

    @property
    def results(self):
        return self.outcome["results"]


class TuneSweep:
    """One driver session's trials as one Tune experiment, under ``runs/ray/``."""

    def __init__(self, store: RunStore, trials: list[TrialRow], workers: int | None):
        self.store, self.trials, self.workers = store, trials, workers
        self.specs = {}
        for t in trials:
            config = RunConfig.model_validate_json(t.config_json)
            config.train.threads = 1  # one CPU per trial, as Ray accounts them
            self.specs[t.trial] = (str(store.run_dir(t.run_id).resolve()), config.model_dump_json())
        self.sweep_id = trials[0].run_id.rsplit("-", 1)[0] if trials else "sweep"

    def tuner(self, channel, abort: AbortSwitch):
        quiet_tune()
        trainable = tune.with_resources(tune.with_parameters(train_trial, channel=channel, trials=self.specs),
                                        {"cpu": 1})
        return tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search(list(self.specs))},  # in the driver's order
            tune_config=tune.TuneConfig(max_concurrent_trials=self.workers, reuse_actors=False),
            run_config=run_config(self.store, self.sweep_id, abort),
        )

    def run(self, stop: Callable[[], bool]) -> Iterator[tuple[int, Event]]:
        if not self.trials:
            return
        channel = ray.remote(num_cpus=0)(Channel).remote()
        abort = AbortSwitch()
        fit = TuneFit(self.tuner(channel, abort), channel, abort)
        progress: dict[int, tuple[int, int]] = {}  # trial -> (step, episode) of its latest event
        finished: set[int] = set()
        with contextlib.closing(fit.batches(stop)) as batches:
            for items in batches:
                for trial, event in items:
                    if isinstance(event, RunStarted):
                        progress[trial] = (event.start_step, event.start_episode)
                    else:
                        progress[trial] = position(event, *progress.get(trial, (0, 0)))
                    if isinstance(event, Finished):
                        finished.add(trial)
                    yield trial, event
        yield from self._unreported_ends(fit.results, progress, finished, fit.stopping)

    def _unreported_ends(self, results, progress, finished, stopping) -> Iterator[tuple[int, Event]]:
        """A Finished for every trial that began but did not report its end: ``failed`` where
        Ray gave up on it (its worker died ``_MAX_FAILURES`` + 1 times, say); ``interrupted``
        where its worker died and Ray's retry began after the stop, since the retry then
        returns at once, keeping the last checkpoint. After a stop, trials that never began
        stay pending."""
        errors = {r.config["trial"]: r.error for r in results if r.config}
        for t in self.trials:
            if t.trial in finished or (stopping and t.trial not in progress):
                continue
            step, episode = progress.get(t.trial, (0, 0))
            error = errors.get(t.trial)
            if error is not None:
                yield t.trial, Finished("failed", step, episode, f"Ray gave up on the trial: {last_line(error)}")
            elif stopping:
                yield t.trial, Finished("interrupted", step, episode, _STOPPED_BEFORE_RETRY)
            else:
                yield t.trial, Finished("failed", step, episode, "the trial ended without reporting its end")


def ray_backend(workers: int | None, address: str | None) -> Backend:
    """Ray is up (started or joined) when this returns; it goes down when the sweep ends."""
    connect(workers, address)

    def run(store: RunStore, trials: list[TrialRow], stop: Callable[[], bool]) -> Iterator[tuple[int, Event]]:
        # Ray's driver prints a dead worker's report to sys.stdout, where --json lines go; the
        # recorders write to the stdout they were given, so only such prints move to stderr.
        with contextlib.redirect_stdout(sys.stderr):
            try:
                yield from TuneSweep(store, trials, workers).run(stop)
            finally:
                ray.shutdown()  # stops the Ray we started; from a joined cluster, only disconnects

    return run
