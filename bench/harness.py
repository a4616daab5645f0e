"""Plan the rows, run each in a fresh process, interleaved and repeated, and report medians.

Rows of a repeat run in a fixed order, reversed every other repeat (A B C, C B A, ...), so
a slow drift of the machine's load weighs on every row alike. Each measurement is its own
``python -m bench.worker`` process: impls cannot disturb each other, and its peak resident
memory is the row's.

The thread-scaling rows (Pendulum-v1, uniform, buffer 10^6; ddpg-tui and SB3) time the same
case at 1, 2 and every core's torch threads, and at each impl's own default count here, in a
group of their own after that env and buffer's other rows; every other row runs at --threads.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shlex
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from bench import big, store_scale
from bench.impls import IMPLS, LOG_EVERY, Case
from bench.settings import STRATEGIES, Settings

ROOT = Path(__file__).resolve().parents[1]
MEMORY_ENV = "BipedalWalker-v3"
THREAD_ENV, THREAD_BUFFER = "Pendulum-v1", 1_000_000  # where the thread-scaling rows are, uniform sampling
THREAD_IMPLS = ("ddpg-tui", "sb3")


@dataclass(frozen=True)
class Mode:
    envs: tuple[str, ...]
    buffers: tuple[int, ...]
    strategy_buffers: tuple[int, ...]  # where non-uniform strategies are measured
    prefill: int  # synthetic transitions written first (at most the buffer's size)
    skip: int  # updated steps after the warm-up that are not timed
    window: int  # timed steps
    repeats: int
    memory_size: int  # capacity of the memory rows (0: none)
    populations: tuple[int, ...] = (4,)  # members of the population rows (0: none); Pendulum-v1
    gpu_population: int = 32  # members of the GPU population row, where torch sees a GPU
    big_size: int = 0  # capacity of the big-buffer rows (bench.big; 0: none)
    batching_rounds: int = 10  # alternating rounds of the population rows' batching measurement
    td3_buffers: tuple[int, ...] | None = None  # where the TD3 rows are measured (None: every buffer)
    named_only: tuple[str, ...] = ()  # impls measured only where --impl names them


FULL = Mode(("Pendulum-v1", "BipedalWalker-v3"), (10_000, 1_000_000), (10_000, 1_000_000),
            1_000_000, 200, 1_500, 3, 1_000_000, big_size=10_000_000)
# About three minutes on 2 cores: five batching rounds and one store repeat (the memory rows stay
# at 10^6, where their target is); of the TD3 rows, only the pair of the float32 target (and
# the bfloat16 one where the CPU has native bfloat16 products), at 10^6 only.
QUICK = Mode(("Pendulum-v1",), (10_000, 1_000_000), (1_000_000,), 100_000, 100, 300, 2, 1_000_000,
             batching_rounds=5, td3_buffers=(1_000_000,), named_only=("cleanrl-td3",))


@dataclass
class Row:
    env: str
    strategy: str
    buffer: int
    impl: str
    threads: int | None = None  # torch threads; None: the run's --threads
    sps: list[float] = field(default_factory=list)
    cpu_sps: list[float] = field(default_factory=list)
    peak_mb: list[float] = field(default_factory=list)
    error: str | None = None

    def record(self) -> dict:
        """The JSON row: medians over the repeats (``cpu_sps``: steps per CPU second)."""
        median = lambda xs: statistics.median(xs) if xs and not self.error else None  # noqa: E731
        return {"env": self.env, "strategy": self.strategy, "buffer": self.buffer, "impl": self.impl,
                "sps": median(self.sps), "peak_mb": median(self.peak_mb), "cpu_sps": median(self.cpu_sps)}

    def label(self) -> str:
        threads = "" if self.threads is None else f" {self.threads} thread{'s' * (self.threads != 1)}"
        return f"{self.env} {self.strategy} {self.buffer:,} {self.impl}{threads}"


def available(impl: str) -> bool:
    module = IMPLS[impl].module
    return module is None or importlib.util.find_spec(module) is not None


def asked_impls(mode: Mode, names: list[str] | None) -> list[str]:
    """The impls --impl names, or else every impl but those the mode measures only when named."""
    return list(names) if names else [i for i in IMPLS if i not in mode.named_only]


def _neighbour_order(row: Row) -> int:
    """Within one env and buffer: softmax, stratified, ddpg-tui uniform, the peers, then the rest,
    so every row a target compares runs next to (or one row from) its reference."""
    if row.impl != "ddpg-tui":
        return 3
    return {"softmax": 0, "stratified": 1, "uniform": 2}.get(row.strategy, 4)


def default_threads(settings: Settings) -> dict[str, int]:
    """The torch threads each impl of the thread rows trains with by default here: ddpg-tui's
    ``train.threads = "auto"``, and SB3's, which sets none: torch's default in a fresh process."""
    from ddpg.run.threads import resolve_threads

    proc = subprocess.run([sys.executable, "-c", "import torch; print(torch.get_num_threads())"],
                          capture_output=True, text=True, timeout=600, check=True)
    return {"ddpg-tui": resolve_threads("auto", list(settings.hidden)), "sb3": int(proc.stdout)}


def thread_counts(default: int) -> list[int]:
    """The thread rows' counts for an impl whose default count here is ``default``."""
    return sorted({1, 2, os.cpu_count() or 1, default})


def plan(mode: Mode, impls: list[str], strategies: list[str], defaults: dict[str, int] | None = None) -> list[Row]:
    """``defaults``: {impl: its default thread count} of the thread-scaling rows (none without)."""
    rows, defaults = [], defaults or {}
    for env in mode.envs:
        for buffer in mode.buffers:
            group = []
            for impl in impls:
                for strategy in strategies:
                    wanted = strategy == "uniform" or buffer in mode.strategy_buffers
                    if IMPLS[impl].algorithm == "td3" and mode.td3_buffers is not None:
                        wanted = wanted and buffer in mode.td3_buffers
                    if wanted and strategy in IMPLS[impl].strategies:
                        group.append(Row(env, strategy, buffer, impl))
            rows += sorted(group, key=_neighbour_order)  # stable: impls keep their order
            if (env, buffer) == (THREAD_ENV, THREAD_BUFFER) and "uniform" in strategies:
                rows += [Row(env, "uniform", buffer, impl, n) for impl in THREAD_IMPLS
                         if impl in impls and impl in defaults for n in thread_counts(defaults[impl])]
    return rows


# impl with every product in float32 -> the same impl with "auto" products
FLOAT32_TWINS = {"ddpg-tui-float32": "ddpg-tui", "ddpg-tui-td3-float32": "ddpg-tui-td3"}


def float32_stand_ins(impls: list[str]) -> dict[str, str]:
    """{"ddpg-tui-float32": "ddpg-tui"} (and TD3's pair alike) where both are asked for and
    "auto" means float32 here (no native bfloat16 products): the two would time the same path."""
    from ddpg.algorithm.device import bf16_products_available

    if bf16_products_available():
        return {}
    return {f32: auto for f32, auto in FLOAT32_TWINS.items() if {f32, auto} <= set(impls)}


def run_job(job: dict) -> dict:
    # -m from the checkout: bench and the checkout's ddpg/app first on sys.path
    proc = subprocess.run([sys.executable, "-m", "bench.worker", json.dumps(job)], cwd=ROOT,
                          capture_output=True, text=True, timeout=3_600)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"worker exited {proc.returncode}: {tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure_rows(rows: list[Row], mode: Mode, settings: Settings, threads: int, log) -> None:
    for r in range(mode.repeats):
        for i, row in enumerate(rows if r % 2 == 0 else rows[::-1]):
            if row.error:
                continue
            case = Case(row.env, row.strategy, row.buffer, row.impl, mode.prefill, mode.skip, mode.window)
            want = threads if row.threads is None else row.threads
            job = {"kind": "speed", "threads": want, "settings": settings.to_dict(),
                   "case": {k: v for k, v in asdict(case).items() if k != "settings"}}
            t0 = time.perf_counter()
            try:
                out = run_job(job)
            except (RuntimeError, subprocess.TimeoutExpired, ValueError) as exc:
                row.error = str(exc)
                log(f"  {row.label()}: FAILED {exc}")
                continue
            if out["threads"] != want:
                row.error = f"ran with {out['threads']} torch threads, not {want}"
            row.sps.append(out["sps"])
            row.cpu_sps.append(out["cpu_sps"])
            row.peak_mb.append(out["peak_mb"])
            log(f"[{r + 1}/{mode.repeats} {i + 1}/{len(rows)}] {row.label()}: {out['sps']:.1f} steps/s "
                f"({out['cpu_sps']:.1f} per CPU s), {out['peak_mb']:.0f} MB ({time.perf_counter() - t0:.0f} s)")


def measure_memory(mode: Mode, strategies: list[str], threads: int, log) -> list[dict]:
    out = []
    for strategy in strategies:
        job = {"kind": "memory", "threads": threads, "env": MEMORY_ENV, "buffer": mode.memory_size,
               "strategy": strategy}
        try:
            result = run_job(job)
        except (RuntimeError, subprocess.TimeoutExpired, ValueError) as exc:
            result = {"error": str(exc)}
        out.append({"env": MEMORY_ENV, "strategy": strategy, "buffer": mode.memory_size, **result})
        log(f"memory {strategy} {mode.memory_size:,}: "
            + (result.get("error") or f"{result['ratio']:.3f}x raw ({result['arrays_mb']:.0f} MB arrays, "
               f"{result['rss_growth_mb']:.0f} MB RSS growth, raw {result['raw_mb']:.0f} MB)"))
    return out


def measure_populations(mode: Mode, threads: int, log) -> list[dict]:
    """Population rows: one process of K members (threads: the machine's cores) against K
    single-threaded processes at once; plus a GPU population where torch sees a GPU."""
    import torch

    from bench.population import batching_updates, measure_separate, population_case

    cores = os.cpu_count() or 1
    plans = [(k, "cpu") for k in mode.populations if k > 0]
    if torch.cuda.is_available() and mode.gpu_population > 0:
        plans.append((mode.gpu_population, "cuda"))
    out = []
    for members, device in plans:
        row = {"env": "Pendulum-v1", "members": members, "device": device}
        job = {"kind": "population", "threads": cores if device == "cpu" else threads, "env": row["env"],
               "members": members, "device": device, "skip": mode.skip, "window": mode.window}
        try:
            row["population_sps"] = run_job(job)["sps"]
            if device == "cpu":
                row["separate_sps"] = measure_separate(population_case(row["env"], mode.skip, mode.window),
                                                       members, str(ROOT))["sps"]
                row.update(run_job({"kind": "batching", "threads": 1, "env": row["env"], "members": members,
                                    "rounds": mode.batching_rounds, "updates": batching_updates(mode.window)}))
        except (RuntimeError, subprocess.TimeoutExpired, ValueError) as exc:
            row["error"] = str(exc)
        out.append(row)
        log(f"population {members} on {device}: " + (row.get("error") or
            f"{row['population_sps']:.1f} aggregate steps/s" +
            (f" vs {row['separate_sps']:.1f} as separate processes" if "separate_sps" in row else "") +
            (f"; update per member {row['alone_ms']:.2f} ms alone, {row['batched_ms']:.2f} ms batched"
             if "alone_ms" in row else "")))
    return out


def _choices(names) -> str:
    """Choices as the rest of the command line writes them: ``[a|b]``."""
    return "[" + "|".join(names) + "]"


def parse_args(argv: list[str], prog: str) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=prog, description="Training steps/s of ddpg-tui, SB3 and CleanRL-style "
                                "loops, DDPG and TD3, on identical settings; writes BENCHMARKS.md.")
    p.add_argument("--quick", action="store_true", help="a short version (Pendulum only, ~3 minutes)")
    p.add_argument("--json", action="store_true", help="print one JSON object per measured row on stdout")
    p.add_argument("--out", type=Path, metavar="FILE", help="the report to (over)write [BENCHMARKS.md; --only big: "
                   "BENCHMARKS-big.md; --only store: none]")
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch threads, the same for every impl "
                   "(but the thread-scaling rows')")
    p.add_argument("--no-thread-rows", action="store_true", help="no thread-scaling rows (ddpg-tui and SB3 at "
                   "1, 2, every core's and their default torch threads, Pendulum-v1, uniform, buffer 10^6)")
    p.add_argument("--env", action="append", metavar="ENV_ID", help="env id (repeatable) [mode's]")
    p.add_argument("--buffer", action="append", type=int, metavar="N", help="buffer capacity (repeatable) [mode's]")
    p.add_argument("--impl", action="append", choices=list(IMPLS), metavar=_choices(IMPLS),
                   help="impl (repeatable) [all; --quick: all but cleanrl-td3]")
    p.add_argument("--strategy", action="append", choices=list(STRATEGIES), metavar=_choices(STRATEGIES), help="strategy (repeatable) [all]")
    p.add_argument("--only", choices=["big", "store"], metavar=_choices(["big", "store"]), help="only this part: big, the 10^7-transition buffer "
                   "rows (memory, sampling cost, checkpoints; writes --out, BENCHMARKS-big.md by default); "
                   "store, the run store at scale (bench/store_scale.py; prints its section)")
    for name, what in (("prefill", "synthetic transitions written before timing"),
                       ("skip", f"updated steps not timed (multiple of {LOG_EVERY})"),
                       ("window", f"timed steps (multiple of {LOG_EVERY})"), ("repeats", "repeats"),
                       ("memory-size", "capacity of the memory rows, 0 for none"),
                       ("population", "members of the CPU population row, 0 for none"),
                       ("big-size", "capacity of the big-buffer rows, 0 for none"),
                       ("warmup", f"random-action steps before updates [{Settings().warmup}]")):
        p.add_argument(f"--{name}", type=int, metavar="N", help=what if name == "warmup" else f"{what} [mode's]")
    store_scale.add_arguments(p, quick=False)
    args = p.parse_args(argv)
    if args.only == "big" and args.out is None:
        args.out = ROOT / "BENCHMARKS-big.md"  # a part alone never overwrites the full report
    if args.only != "store":  # the store's part alone writes only where --out says
        args.out = args.out or ROOT / "BENCHMARKS.md"
    if any(v is not None and v % LOG_EVERY for v in (args.skip, args.window)) or args.skip == 0:
        p.error(f"--skip and --window must be positive multiples of {LOG_EVERY}")
    return args


def store_only(args: argparse.Namespace, log) -> int:
    """``--only store``: the run store's section and its target lines on stdout (and in
    ``--out`` where given), for pasting into BENCHMARKS.md without the half hour of the rest."""
    result = store_scale.run_from_args(args, log=log)
    if result is None:
        log("--only store --runs 0: nothing to measure")
        return 2
    text = "\n".join([*result.section(), "Its lines of \"Ratios against the targets\":", "",
                      *[f"- {line}" for line in result.ratio_lines()], ""])
    print(text)
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
    return 1 if any(t.error for t in result.timings) else 0


def main(argv: list[str] | None = None, prog: str = "python -m bench") -> int:
    from bench.report import Report, machine
    from ddpg.algorithm.device import bf16_products_available

    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv, prog)
    mode = QUICK if args.quick else FULL
    overrides = {"envs": args.env and tuple(args.env), "buffers": args.buffer and tuple(args.buffer),
                 "prefill": args.prefill, "skip": args.skip, "window": args.window,
                 "repeats": args.repeats, "memory_size": args.memory_size,
                 "populations": None if args.population is None else (args.population,),
                 "big_size": args.big_size}
    mode = replace(mode, **{k: v for k, v in overrides.items() if v is not None})
    if args.buffer:
        mode = replace(mode, strategy_buffers=mode.buffers, td3_buffers=None)
    settings = Settings() if args.warmup is None else Settings(warmup=args.warmup)
    log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    if args.only == "store":
        return store_only(args, log)
    asked = asked_impls(mode, args.impl)
    impls = [i for i in asked if available(i)]
    skipped = [i for i in asked if i not in impls]
    stand_ins = float32_stand_ins(impls)
    impls = [i for i in impls if i not in stand_ins]
    strategies = args.strategy or list(STRATEGIES)

    started = time.time()
    info = machine(args.threads)
    rows, memory, populations, defaults = [], [], [], {}
    if args.only is None:
        defaults = {} if args.no_thread_rows else default_threads(settings)
        rows = plan(mode, impls, strategies, defaults)
        notes = [f"not installed: {', '.join(skipped)}"] if skipped else []
        notes += [f"{impl}: the {source} rows (float32 products on this CPU)" for impl, source in stand_ins.items()]
        log("; ".join([f"{len(rows)} rows x {mode.repeats} repeats", *notes]))
        measure_rows(rows, mode, settings, args.threads, log)
        memory = measure_memory(mode, strategies, args.threads, log) if mode.memory_size else []
        populations = measure_populations(mode, args.threads, log)
    big_rows = big.measure_all(mode.big_size, strategies, args.threads, run_job, log) if mode.big_size else []
    store = store_scale.run_from_args(args, log=log) if args.only is None else None
    report = Report(rows, memory, mode, settings, info, " ".join([prog, *map(shlex.quote, argv)]),
                    started, time.time(), skipped, populations, big_rows, store, stand_ins,
                    bf16_products_available(), defaults)
    args.out.write_text(report.markdown(), encoding="utf-8")
    log(f"wrote {args.out}")
    for line in report.ratio_lines():
        log(line)
    if args.json:
        for row in rows:
            print(json.dumps({**row.record(), "threads": row.threads or args.threads}), flush=True)
        for m in memory:  # memory rows: the same keys (sps null) and the buffer's own sizes
            extra = {k: m[k] for k in ("raw_mb", "arrays_mb", "rss_growth_mb", "ratio", "loops_mb") if k in m}
            print(json.dumps({"env": m["env"], "strategy": m["strategy"], "buffer": m["buffer"],
                              "impl": "ddpg-tui", "sps": None, "peak_mb": m.get("peak_mb"), **extra}))
        for b in big_rows:
            print(json.dumps({"impl": "ddpg-tui", "sps": None, "peak_mb": b.get("peak_mb_write"), **b}))
    return 1 if any(r.error for r in rows) or any("error" in m for m in [*memory, *big_rows]) else 0
