"""BENCHMARKS.md: the machine, the command, the table and the target ratios with pass/fail."""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import time
from dataclasses import dataclass

from bench.settings import STRATEGIES

# (numerator impl, denominator impl, at least): steps/s ratios, targets on Pendulum-v1 only.
# steps/s ratio impl / peer, uniform sampling, every buffer size: at least, per env.
SPEED_TARGETS = [
    ("ddpg-tui", "sb3", {"Pendulum-v1": 2.5}),
    ("ddpg-tui-float32", "sb3", {"Pendulum-v1": 2.2, "BipedalWalker-v3": 2.0}),
    ("ddpg-tui", "cleanrl", {"Pendulum-v1": 1.5}),
]
# TD3's, the same way, one thread; the last field, bfloat16: the numerator's "auto" rows
# multiply in bfloat16 only where the CPU does it natively, and where it does not, the line
# says so instead of giving a number.
TD3_SPEED_TARGETS = [
    ("ddpg-tui-td3-float32", "sb3-td3", {"Pendulum-v1": 1.5}, False),
    ("ddpg-tui-td3", "sb3-td3", {"Pendulum-v1": 2.5}, True),
    ("ddpg-tui-td3-float32", "cleanrl-td3", {}, False),
]
TARGET_ENV = "Pendulum-v1"
# step-time ratio strategy / uniform (same impl) at a buffer of 10^6: at most.
STEP_TIME_TARGETS = {"softmax": 1.10, "stratified": 1.05, "per": 1.10, "lap": 1.10}
STRATEGY_BUFFER = 1_000_000
MEMORY_TARGET = 1.1  # buffer bytes / raw float32 transition bytes, at most
BIG_SAMPLING_TARGET = 1.2  # sample(256) cost / uniform's, at the big buffer size, at most
THREAD_TARGET = 1.5  # steps/s ddpg-tui at its "auto" threads / at 1 thread (the thread rows): at least


def _read(path: str, key: str) -> str:
    try:
        with open(path) as f:
            return next((line.split(":", 1)[1].strip() for line in f if line.startswith(key)), "?")
    except OSError:
        return "?"


def _version(module: str) -> str:
    try:
        from importlib.metadata import version

        return version(module)
    except Exception:
        return "not installed"


def machine(threads: int) -> dict[str, str]:
    from ddpg.algorithm.device import bf16_products_available

    return {
        "commit": _commit(), "CPU": _read("/proc/cpuinfo", "model name"), "cores": str(os.cpu_count()),
        "OS": platform.platform(), "Python": platform.python_version(), "torch": _version("torch"),
        "native bfloat16 products": "yes" if bf16_products_available() else "no",
        "torch threads (every row but the Threads section's)": str(threads), "numpy": _version("numpy"),
        "gymnasium": _version("gymnasium"), "stable-baselines3": _version("stable-baselines3"),
        "load average at start": _loadavg(),
    }


def _commit() -> str:
    """The checkout's commit (and "+ changes" where its tracked files differ), "?" outside git."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=30, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "?"
    return f"{head} + changes" if dirty else head


def _loadavg() -> str:
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "?"


def _strategies() -> str:
    params = lambda p: ", ".join(f"{k} {v:g}" for k, v in p.items() if k != "kind")  # noqa: E731
    return "; ".join(f"{name} ({params(p)})" if params(p) else name for name, p in STRATEGIES.items())


def _n_threads(n: int) -> str:
    return f"{n} thread{'s' * (n != 1)}"


def _loops_mb(rows: list[dict]) -> str:
    """The compiled loops' resident memory over the memory rows, as the report words it."""
    values = [r["loops_mb"] for r in rows if "loops_mb" in r]
    if not values:
        return "an unmeasured amount"
    return f"{min(values):.0f}-{max(values):.0f} MB" if min(values) != max(values) else f"{values[0]:.0f} MB"


def _mark(value: float, limit: float, at_least: bool) -> str:
    ok = value >= limit if at_least else value <= limit
    return "PASS" if ok else "FAIL"


@dataclass
class Report:
    rows: list  # harness.Row
    memory: list[dict]
    mode: object  # harness.Mode
    settings: object  # settings.Settings
    info: dict[str, str]
    command: str
    started: float
    finished: float
    skipped: list[str]
    populations: list[dict] = None
    big: list[dict] = None  # bench.big rows
    store: object = None  # store_scale.Result: the run store at scale
    # impl -> the impl whose rows stand for it: "ddpg-tui-float32" -> "ddpg-tui" where "auto"
    # is float32 (no native bfloat16 products), so the same path is not timed twice.
    stand_ins: dict = None
    bf16_products: bool = False  # the CPU multiplies bfloat16 natively ("auto" is bfloat16)
    # impl -> the torch threads it trains with by default here (harness.default_threads)
    thread_defaults: dict = None

    def _row(self, env: str, strategy: str, buffer: int, impl: str, threads: int | None = None):
        """The row of these keys (``threads``: a thread row's count; None: an ordinary row)."""
        for row in self.rows:
            if (row.env, row.strategy, row.buffer, row.impl, row.threads) == (env, strategy, buffer, impl, threads):
                return row if row.record()["sps"] else None
        return None

    def _ratio(self, num: tuple, den: tuple) -> tuple[float, str] | None:
        """``num`` over ``den`` (row keys) as the median of the repeats' own ratios: the two rows
        of one repeat ran next to each other, so a drift of the machine's speed between repeats
        cancels out. The medians' ratio and the CPU-time ratio follow in the text."""
        a, b = self._row(*num), self._row(*den)
        if a is None or b is None or len(a.sps) != len(b.sps):
            return None
        ratios = sorted(x / y for x, y in zip(a.sps, b.sps))
        medians = a.record()["sps"] / b.record()["sps"]
        cpu = a.record()["cpu_sps"] / b.record()["cpu_sps"]
        return statistics.median(ratios), (f"repeats {ratios[0]:.2f}-{ratios[-1]:.2f}, medians' ratio "
                                           f"{medians:.2f}x, {cpu:.2f}x in CPU time")

    def _batching_lines(self) -> list[str]:
        lines = []
        for p in self.populations or []:
            if "alone_ms" not in p:
                continue
            change = p["batched_ms"] / p["alone_ms"] - 1
            lines.append(
                f"Where the time goes, {p['members']} agents: one update per member takes {p['alone_ms']:.2f} ms alone "
                f"and {p['batched_ms']:.2f} ms in a batch of {p['members']} (one thread, the fused update on random "
                f"batches, alternating rounds): {change:+.0%} work per member in the batch. Separate processes "
                f"already keep every core busy, so a population gains on them only what batching saves; 2x would "
                f"need each member's update at half its cost alone.")
        if lines:
            lines.insert(0, "")
        return lines

    def _big_lines(self) -> list[str]:
        from bench.big import ratios_to_uniform

        lines, rows = [], [r for r in self.big or [] if "error" not in r]
        ratios = ratios_to_uniform(rows)
        for r in rows:
            at = f"{r['buffer']:,} {r['env']} transitions"
            ratio = r["memory"]["ratio"]
            lines.append(f"memory {r['strategy']}, {at}: {ratio:.3f}x raw "
                         f"(target <= {MEMORY_TARGET}x: {_mark(ratio, MEMORY_TARGET, False)})")
        for r in rows:
            if r["strategy"] != "uniform" and (r["strategy"], r["buffer"]) in ratios:
                value = ratios[r["strategy"], r["buffer"]]
                lines.append(f"sample(256) cost {r['strategy']} / uniform, {r['buffer']:,} {r['env']} transitions: "
                             f"{value:.2f}x (target <= {BIG_SAMPLING_TARGET}x: "
                             f"{_mark(value, BIG_SAMPLING_TARGET, False)}; {r['sample_us']:.0f} us against "
                             f"{r['sample_us'] / value:.0f} us)")
        steps = ratios_to_uniform(rows, "step_ms")
        for r in rows:
            if r["strategy"] != "uniform" and (r["strategy"], r["buffer"]) in steps:
                value, limit = steps[r["strategy"], r["buffer"]], STEP_TIME_TARGETS.get(r["strategy"])
                target = f"target <= {limit}x: {_mark(value, limit, False)}" if limit else "no target"
                lines.append(f"step time {r['strategy']} / uniform, ddpg-tui, {r['env']}, buffer {r['buffer']:,} "
                             f"(full): {value:.3f}x ({target}; {r['step_ms']:.2f} ms against "
                             f"{r['step_ms'] / value:.2f} ms, one process each, not interleaved)")
        for r in rows:
            lines.append(f"checkpoint {r['strategy']}, {r['buffer']:,} {r['env']} transitions: write "
                         f"{r['write_s']:.2f} s ({r['write_mb']:.0f} MB), the next after {r['gap']:,} more "
                         f"transitions {r['next_write_s']:.2f} s ({r['next_write_mb']:.1f} MB written), read "
                         f"{r['read_s']:.2f} s, {r['disk_mb']:.0f} MB on disk (reported; no target)")
        return lines

    def _big_section(self) -> list[str]:
        out = ["", "## Replay buffers of 10^7 transitions", "",
               "bench/big.py: per strategy, a real `Trainer` on BipedalWalker-v3 whose buffer is filled with "
               "`add()` (synthetic transitions, 200-step episodes). Memory as in the replay memory table. "
               "sample(256): one `sample()` as the trainer calls it, after one `add()`, median of 20 blocks of "
               "100. Checkpoint: the trainer's own (`latest.pt` and the buffer's chunk files), on the full "
               "buffer, then again after ten more episodes' transitions; read: `load_checkpoint` and "
               "`Trainer.restored` in a fresh process, as `resume` does. Step: then, on that full buffer, the "
               "speed rows' settings (float32, one thread), 1,000 trained steps timed after the warm-up and 200 "
               "more, wall time; one process per strategy, one after the other (not interleaved).", "",
               "| strategy | transitions | raw MB | arrays MB | RSS growth MB | memory ratio | sample(256) us | "
               "checkpoint s | MB | next checkpoint s | MB written | read s | on disk MB | peak MB write / read | step ms |",
               "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in self.big:
            if "error" in r:
                out.append(f"| {r['strategy']} | {r['buffer']:,} | failed: {r['error']} |" + " |" * 12)
                continue
            m = r["memory"]
            out.append(f"| {r['strategy']} | {r['buffer']:,} | {m['raw_mb']:.0f} | {m['arrays_mb']:.0f} | "
                       f"{m['rss_growth_mb']:.0f} | {m['ratio']:.3f} | {r['sample_us']:.1f} | {r['write_s']:.2f} | "
                       f"{r['write_mb']:.0f} | {r['next_write_s']:.2f} | {r['next_write_mb']:.1f} | "
                       f"{r['read_s']:.2f} | {r['disk_mb']:.0f} | {r['peak_mb_write']:.0f} / {r['peak_mb_read']:.0f} | "
                       f"{r['step_ms']:.2f} |")
        return out

    def _speed_line(self, num: str, den: str, limits: dict, env: str, buffer: int, what: str = "") -> str | None:
        source = (self.stand_ins or {}).get(num, num)
        ratio = self._ratio((env, "uniform", buffer, source), (env, "uniform", buffer, den))
        if not ratio:
            return None
        value, detail = ratio
        if source != num:
            detail += f"; the {source} rows, float32 on this CPU"
        limit = limits.get(env)
        target = f"target >= {limit}x: {_mark(value, limit, True)}" if limit else "no target"
        return f"steps/s {num} / {den}{what}, {env}, uniform, buffer {buffer:,}: {value:.2f}x ({target}; {detail})"

    def _thread_line(self, what: str, num: tuple, den: tuple, limit: float | None = None) -> str | None:
        if not (ratio := self._ratio(num, den)):
            return None
        value, detail = ratio
        target = f"target >= {limit}x: {_mark(value, limit, True)}" if limit else "no target"
        return f"steps/s {what}, {num[0]}, uniform, buffer {num[2]:,}: {value:.2f}x ({target}; {detail})"

    def _thread_lines(self) -> list[str]:
        """The thread rows: ddpg-tui at its "auto" count over its 1-thread row (the target), the
        two impls' defaults against each other, then every other count over its impl's 1 thread."""
        auto, sb3 = ((self.thread_defaults or {}).get(impl) for impl in ("ddpg-tui", "sb3"))
        first, rest = [], []
        for r in [r for r in self.rows if r.threads is not None]:
            key = lambda impl, n: (r.env, "uniform", r.buffer, impl, n)  # noqa: E731
            if (r.impl, r.threads) == ("ddpg-tui", auto):
                what = f"ddpg-tui {_n_threads(auto)} / 1 thread"
                if auto == 1:
                    first.append(f"steps/s {what}, {r.env}, uniform, buffer {r.buffer:,}: not compared "
                                 "(no target: auto resolves to 1 thread here)")
                else:
                    first.append(self._thread_line(what, key(r.impl, auto), key(r.impl, 1), THREAD_TARGET))
                if sb3:
                    first.append(self._thread_line(f"ddpg-tui default (auto: {_n_threads(auto)}) / sb3 default "
                                                   f"({_n_threads(sb3)})", key(r.impl, auto), key("sb3", sb3)))
            elif r.threads != 1:
                rest.append(self._thread_line(f"{r.impl} {_n_threads(r.threads)} / 1 thread",
                                              key(r.impl, r.threads), key(r.impl, 1)))
        return [line for line in first + rest if line]

    def _threads_section(self) -> list[str]:
        from ddpg.run.threads import AUTO_CAP

        auto, sb3 = ((self.thread_defaults or {}).get(impl) for impl in ("ddpg-tui", "sb3"))
        out = ["", "## Threads", "",
               "Rows as in the table above, at each of these torch thread counts (ddpg-tui's `train.threads`; "
               "SB3's `torch.set_num_threads`), in the same repeats as the other rows and interleaved with them. "
               "Ratio: over the same impl's 1-thread row, the median over the repeats of each repeat's own ratio."]
        if auto and sb3:
            out += ["", f"ddpg-tui's default `train.threads = \"auto\"` resolves on this machine to {_n_threads(auto)} "
                    f"(`ddpg.run.threads.resolve_threads(\"auto\", {list(self.settings.hidden)})`: every core it may "
                    f"use that is not busy when it starts, up to {AUTO_CAP}); SB3's default uses every core: torch's default thread count, "
                    f"{_n_threads(sb3)} here (`torch.get_num_threads()` in a fresh process: the cores, unless "
                    "OMP_NUM_THREADS is set)."]
        out += ["", "| env | buffer | impl | torch threads | steps/s | min-max | steps per CPU s | / 1 thread |",
                "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |"]
        for row in [r for r in self.rows if r.threads is not None]:
            rec = row.record()
            at = f"| {row.env} | {row.buffer:,} | {row.impl} | {row.threads} |"
            if not rec["sps"]:
                out.append(f"{at} failed: {row.error} | | | |")
                continue
            ratio = self._ratio(*((row.env, "uniform", row.buffer, row.impl, n) for n in (row.threads, 1)))
            out.append(f"{at} {rec['sps']:.1f} | {min(row.sps):.0f}-{max(row.sps):.0f} | {rec['cpu_sps']:.1f} | "
                       + (f"{ratio[0]:.2f}x |" if ratio else "- |"))
        return out

    def _td3_lines(self, pairs: list[tuple]) -> list[str]:
        """TD3 against SB3's and the CleanRL-style TD3; the bfloat16 target, on a CPU without
        native bfloat16 products, as a line that says so and no number ("auto" is float32 there,
        and the float32 line already has those rows)."""
        lines = []
        for num, den, limits, bf16 in TD3_SPEED_TARGETS:
            what = " with bfloat16 products" if bf16 else ""
            for env, buffer in pairs:
                if bf16 and not self.bf16_products:
                    if self._row(env, "uniform", buffer, den):
                        limit = limits.get(env)
                        lines.append(f"steps/s {num} / {den}{what}, {env}, uniform, buffer {buffer:,}: not measured, "
                                     "this CPU has no native bfloat16 products (\"auto\" multiplies in float32 here; "
                                     + (f"target >= {limit}x, not judged)" if limit else "no target)"))
                elif line := self._speed_line(num, den, limits, env, buffer, what):
                    lines.append(line)
        return lines

    def ratio_lines(self) -> list[str]:
        lines = []
        pairs = sorted({(r.env, r.buffer) for r in self.rows}, key=lambda p: (p[0] != TARGET_ENV, p))
        for num, den, limits in SPEED_TARGETS:
            lines += [line for env, buffer in pairs if (line := self._speed_line(num, den, limits, env, buffer))]
        lines += self._td3_lines(pairs)
        lines += self._thread_lines()
        for strategy in [s for s in dict.fromkeys(r.strategy for r in self.rows) if s != "uniform"]:
            for env, buffer in pairs:
                ratio = self._ratio((env, "uniform", buffer, "ddpg-tui"), (env, strategy, buffer, "ddpg-tui"))
                if ratio:
                    value, detail = ratio
                    limit = STEP_TIME_TARGETS.get(strategy) if buffer == STRATEGY_BUFFER else None
                    target = f"target <= {limit}x: {_mark(value, limit, False)}" if limit else "no target"
                    lines.append(f"step time {strategy} / uniform, ddpg-tui, {env}, buffer {buffer:,}: "
                                 f"{value:.3f}x ({target}; {detail})")
        from bench.population import TARGET as POPULATION_TARGET

        for p in self.populations or []:
            if "separate_sps" in p:
                ratio = p["population_sps"] / p["separate_sps"]
                lines.append(f"aggregate steps/s population / separate processes, {p['members']} agents, "
                             f"{p['env']}: {ratio:.2f}x (target >= {POPULATION_TARGET}x: "
                             f"{_mark(ratio, POPULATION_TARGET, True)})")
        lines += self._big_lines()
        for m in self.memory:
            if "ratio" in m:
                target = (f"target <= {MEMORY_TARGET}x: {_mark(m['ratio'], MEMORY_TARGET, False)}"
                          if m["buffer"] >= STRATEGY_BUFFER else "no target below 10^6")
                lines.append(f"memory {m['strategy']}, {m['buffer']:,} {m['env']} transitions: "
                             f"{m['ratio']:.3f}x raw ({target})")
        lines += self.store.ratio_lines() if self.store else []
        return lines

    def markdown(self) -> str:
        m, s = self.mode, self.settings
        when = time.strftime("%Y-%m-%d %H:%M %Z", time.localtime(self.started))
        out = [
            "# Benchmarks", "",
            f"Generated by `{self.command}` on {when} in {(self.finished - self.started) / 60:.1f} minutes; "
            "the generator overwrites this file. Absolute numbers drift with the machine's load; "
            "the ratios, measured side by side, are what count.", "",
            "## Machine", "", *[f"- {k}: {v}" for k, v in self.info.items()],
            f"- load average at end: {_loadavg()}", "",
            "## Settings", "",
            f"- Every impl: {'x'.join(map(str, s.hidden))} ReLU networks, batch {s.batch_size}, lr {s.lr:g} "
            f"(actor and critic), Gaussian noise {s.noise_sigma:g}, {s.warmup:,} warm-up steps, one gradient "
            f"update and one policy update per env step (TD3: below), gamma {s.gamma:g}, tau {s.tau:g}, CPU.",
            "- TD3 rows (ddpg-tui-td3 on the fused path, SB3's TD3, a CleanRL-style TD3 loop): the same, with two "
            f"critics, target policy noise {s.policy_noise:g} clipped to {s.noise_clip:g}, one critic update per env "
            f"step, and the actor and every target updated once per {s.policy_delay} critic updates (policy delay). ddpg-tui-td3's products are \"auto\" (bfloat16 where the CPU multiplies it natively), "
            "ddpg-tui-td3-float32's float32.",
            f"- Strategies (ddpg-tui): {_strategies()}; SB3 and the CleanRL-style loop sample uniformly.",
            "- Every impl's process is set up as ddpg-tui's training processes are "
            "(`ddpg.run.process.prepare_training_process`): denormal floats flushed to zero, freed memory "
            "kept in the heap (16 MiB per agent).",
            f"- Each buffer is first pre-filled with min(capacity, {m.prefill:,}) synthetic transitions "
            "(random observations and actions, rewards in the env's range, 200-step episodes); the "
            "warm-up then runs as usual.",
            f"- Timed: {m.window:,} steps (env step and update), starting {m.skip:,} updated steps after the "
            f"warm-up. Median of {m.repeats} repeat(s), each row in a fresh process, rows interleaved "
            "(order reversed every other repeat); min-max is the spread over the repeats.",
            "- Ratios: the median over the repeats of each repeat's own ratio. The rows a ratio compares "
            "run next to each other in every repeat, so the machine's speed, which drifts over minutes, "
            "weighs on both alike; the ratio of the medians follows in brackets.",
            "- Steps per CPU s: the same window over the process's own CPU time, which other processes "
            "on a shared machine disturb less (with one torch thread it equals steps/s on an idle "
            "machine). The targets are judged on steps/s.",
            "- Peak MB: the row's process's peak resident memory, interpreter and libraries included.",
            "- TensorBoard, which runs write by default, is outside these rows (they time the training "
            "loop); its cost is measured apart, in docs/speed.md.", "",
            "## Commands", "",
            "```",
            "pip install -c constraints.txt -e '.[bench]'   # SB3; its rows are skipped without it",
            "ddpg-tui bench            # full (python -m bench from the repo root works too)",
            "ddpg-tui bench --quick    # about three minutes; --json prints one object per row",
            "ddpg-tui bench --only big     # the 10^7-buffer rows alone, into BENCHMARKS-big.md",
            "ddpg-tui bench --only store   # only the run store at scale; prints its section",
            "```", "",
            "## Steps per second", "",
            "| env | strategy | buffer | impl | steps/s | min-max | steps per CPU s | peak MB |",
            "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: |",
        ]
        for row in [r for r in self.rows if r.threads is None]:
            rec = row.record()
            sps = (f"{rec['sps']:.1f} | {min(row.sps):.0f}-{max(row.sps):.0f} | {rec['cpu_sps']:.1f}"
                   if rec["sps"] else f"failed: {row.error} | |")
            peak = f"{rec['peak_mb']:.0f}" if rec["peak_mb"] else ""
            out.append(f"| {row.env} | {row.strategy} | {row.buffer:,} | {row.impl} | {sps} | {peak} |")
        if self.skipped:
            out += ["", f"Not installed, so not measured: {', '.join(self.skipped)} "
                    "(`pip install -e '.[bench]'`)."]
        for impl, source in (self.stand_ins or {}).items():
            out += ["", f"This CPU has no native bfloat16 products, so {source}'s \"auto\" products are float32: "
                    f"its rows stand for {impl}, which is not timed again."]
        if any(r.threads is not None for r in self.rows):
            out += self._threads_section()
        if self.memory:
            out += ["", "## Replay memory", "",
                    "Raw: capacity x 4 bytes x (obs + action + reward + next_obs + done). Arrays: every numpy "
                    "array the buffer holds (storage and sampler). RSS growth: the process's resident memory "
                    "after filling every slot with `add()` and sampling once, less before the buffer was made. "
                    "Ratio: the larger of the two over raw. The trees' compiled loops are loaded before the "
                    f"baseline: their libraries (numba, LLVM) took {_loops_mb(self.memory)} of resident memory in "
                    "each process, once, whatever the buffer.", "",
                    "| env | strategy | transitions | raw MB | arrays MB | RSS growth MB | ratio |",
                    "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
            for r in self.memory:
                if "error" in r:
                    out.append(f"| {r['env']} | {r['strategy']} | {r['buffer']:,} | failed: {r['error']} | | | |")
                else:
                    out.append(f"| {r['env']} | {r['strategy']} | {r['buffer']:,} | {r['raw_mb']:.1f} | "
                               f"{r['arrays_mb']:.1f} | {r['rss_growth_mb']:.1f} | {r['ratio']:.3f} |")
        if self.populations:
            cores = os.cpu_count()
            out += ["", "## Populations", "",
                    f"`--population K` on Pendulum-v1 (buffer 10,000, the settings above, no pre-fill): K agents "
                    f"in one process with batched networks ({cores} torch threads on the CPU) against the same K "
                    "agents as K single-threaded processes started together. Aggregate steps/s: K x the timed "
                    "window over the population's wall time; the separate processes' rates summed.", "",
                    "| agents | device | population steps/s | separate processes steps/s | ratio |",
                    "| ---: | --- | ---: | ---: | ---: |"]
            for p in self.populations:
                if "error" in p:
                    out.append(f"| {p['members']} | {p['device']} | failed: {p['error']} | | |")
                    continue
                sep = p.get("separate_sps")
                ratio = f"{p['population_sps'] / sep:.2f}" if sep else "-"
                out.append(f"| {p['members']} | {p['device']} | {p['population_sps']:.1f} | "
                           f"{f'{sep:.1f}' if sep else '-'} | {ratio} |")
            out += self._batching_lines()
        if self.big:
            out += self._big_section()
        if self.store:
            out += ["", *self.store.section()[:-1]]
        out += ["", "## Ratios against the targets", "", *[f"- {line}" for line in self.ratio_lines()], ""]
        return "\n".join(out)
