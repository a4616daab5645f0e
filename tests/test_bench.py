"""The benchmark harness on tiny settings: row schema, the report, the ratio marks."""

import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

from bench.harness import FULL, Row, plan
from bench.impls import Case
from bench.memory import array_bytes, raw_bytes
from bench.report import Report
from bench.settings import Settings
from bench.store_scale import Result, Store, Timing

KEYS = {"env", "strategy", "buffer", "impl", "sps", "peak_mb"}  # every row has these; it may have more
WINDOW = 50  # timed steps
TINY = ["--env", "Pendulum-v1", "--buffer", "1000", "--strategy", "uniform", "--warmup", "300",
        "--skip", "50", "--window", str(WINDOW), "--prefill", "1000", "--repeats", "1", "--memory-size", "2000", "--population", "2",
        "--big-size", "3000"]
TINY += ["--runs", "0"]  # no run store rows: test_bench_only_store_* times them


@pytest.mark.slow
def test_bench_command_prints_rows_and_writes_the_report(tmp_path):
    out = tmp_path / "BENCH.md"
    started = time.perf_counter()
    proc = run_cli("bench", *TINY, "--impl", "ddpg-tui", "--impl", "cleanrl", "--json", "--out", str(out),
                   timeout=300)  # a loaded CI machine: the command alone takes ~40 s
    elapsed = time.perf_counter() - started
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert all(KEYS <= set(r) for r in rows)
    speed = [r for r in rows if r["sps"] is not None]
    assert {r["impl"] for r in speed} == {"ddpg-tui", "cleanrl"}
    # The 50 timed steps ran inside the command: at least 50 steps over its whole wall time.
    assert all(WINDOW / elapsed <= r["sps"] < math.inf and r["cpu_sps"] > 0 for r in speed)
    assert all(r["peak_mb"] > 0 and r["buffer"] == 1000 for r in speed)
    (memory,) = [r for r in rows if r["sps"] is None and "raw_mb" in r]
    assert memory["env"] == "BipedalWalker-v3" and memory["raw_mb"] == pytest.approx(2000 * 4 * 54 / 2**20)
    assert memory["loops_mb"] >= 0  # the compiled loops' libraries, loaded before the baseline
    (big,) = [r for r in rows if "memory" in r]
    assert big["buffer"] == 3000 and big["memory"]["raw_mb"] == pytest.approx(3000 * 4 * 54 / 2**20)
    assert big["sample_us"] > 0 and big["write_s"] > 0 and big["read_s"] > 0 and big["step_ms"] > 0
    assert big["disk_mb"] > big["memory"]["raw_mb"]  # the rows and the networks

    text = out.read_text()
    assert "| env | strategy | buffer | impl | steps/s | min-max | steps per CPU s | peak MB |" in text
    assert "| Pendulum-v1 | uniform | 1,000 | cleanrl |" in text
    assert "ddpg-tui bench --env Pendulum-v1" in text and "## Machine" in text
    assert "steps/s ddpg-tui / cleanrl, Pendulum-v1, uniform, buffer 1,000" in text
    assert "## Populations" in text and "| 2 | cpu |" in text
    assert "population / separate processes, 2 agents, Pendulum-v1" in text
    assert "their libraries (numba, LLVM) took" in text
    assert "## Replay buffers of 10^7 transitions" in text and "| uniform | 3,000 |" in text
    assert "memory uniform, 3,000 BipedalWalker-v3 transitions" in text
    assert "checkpoint uniform, 3,000 BipedalWalker-v3 transitions: write" in text
    saved = re.search(r"one update per member takes ([\d.]+) ms alone and ([\d.]+) ms in a batch of 2", text)
    assert saved and float(saved[1]) > 0 and float(saved[2]) > 0


def test_sb3_row_in_process():
    pytest.importorskip("stable_baselines3")
    import torch

    from bench.impls import IMPLS

    case = Case("Pendulum-v1", "uniform", 1000, "sb3", prefill=1000, skip=50, window=50,
                settings=Settings(warmup=300))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the worker does: more threads on a busy machine crawl
    try:
        started = time.perf_counter(), time.process_time()
        rates = IMPLS["sb3"].measure(case, 1)
        wall, cpu = time.perf_counter() - started[0], time.process_time() - started[1]
    finally:
        torch.set_num_threads(threads)
    # The timed window is a part of the call, in wall and in CPU time.
    assert case.window / wall <= rates["sps"] < math.inf and case.window / cpu <= rates["cpu_sps"] < math.inf


def test_full_plan_measures_every_strategy_for_ddpg_tui_and_uniform_for_the_others():
    rows = plan(FULL, ["ddpg-tui", "sb3", "cleanrl"], ["uniform", "softmax", "stratified"], {"ddpg-tui": 2})
    rows = [r for r in rows if r.threads is None]  # the thread rows: test_the_thread_rows_*
    assert len(rows) == 2 * 2 * 5
    assert {r.strategy for r in rows if r.impl != "ddpg-tui"} == {"uniform"}


def test_rows_a_target_compares_run_next_to_each_other():
    rows = plan(FULL, ["ddpg-tui", "sb3", "cleanrl"], ["uniform", "softmax", "stratified", "per"])
    keys = [(r.env, r.buffer, r.strategy, r.impl) for r in rows]
    for env in FULL.envs:
        for buffer in FULL.buffers:
            at = keys.index((env, buffer, "uniform", "ddpg-tui"))
            assert keys[at + 1] == (env, buffer, "uniform", "sb3")
            assert keys[at - 1] == (env, buffer, "stratified", "ddpg-tui")
            assert abs(keys.index((env, buffer, "uniform", "cleanrl")) - at) <= 2
            assert abs(keys.index((env, buffer, "softmax", "ddpg-tui")) - at) <= 2


def _row(strategy, impl, sps, buffer=1_000_000, threads=None):
    sps = sps if isinstance(sps, list) else [sps]
    return Row("Pendulum-v1", strategy, buffer, impl, threads, sps=sps, cpu_sps=sps, peak_mb=[300.0] * len(sps))


def test_a_ratio_is_the_median_of_each_repeats_own_ratio():
    # The machine is slower in repeat 2 for both impls; the ratio of the medians (330 / 150)
    # would mix repeat 2's ddpg-tui row with repeat 3's SB3 row.
    rows = [_row("uniform", "ddpg-tui", [440.0, 330.0, 300.0]), _row("uniform", "sb3", [160.0, 120.0, 150.0])]
    (line,) = Report(rows, [], FULL, Settings(), {}, "x", 0.0, 1.0, []).ratio_lines()
    assert "ddpg-tui / sb3, Pendulum-v1, uniform, buffer 1,000,000: 2.75x (target >= 2.5x: PASS" in line
    assert "repeats 2.00-2.75" in line and "medians' ratio 2.20x" in line


def test_ratio_lines_mark_each_target():
    rows = [_row("uniform", "ddpg-tui", 300.0), _row("uniform", "sb3", 100.0),
            _row("uniform", "ddpg-tui-float32", 210.0),
            _row("uniform", "cleanrl", 250.0), _row("softmax", "ddpg-tui", 280.0),
            _row("stratified", "ddpg-tui", 200.0), _row("per", "ddpg-tui", 230.0)]
    memory = [{"env": "BipedalWalker-v3", "strategy": "uniform", "buffer": 1_000_000, "ratio": 1.01}]
    lines = Report(rows, memory, FULL, Settings(), {}, "x", 0.0, 1.0, []).ratio_lines()
    assert "ddpg-tui / sb3, Pendulum-v1, uniform, buffer 1,000,000: 3.00x (target >= 2.5x: PASS" in lines[0]
    assert "ddpg-tui-float32 / sb3" in lines[1] and "2.10x (target >= 2.2x: FAIL" in lines[1]
    assert "ddpg-tui / cleanrl" in lines[2] and "1.20x" in lines[2] and "FAIL" in lines[2]
    assert "softmax / uniform" in lines[3] and "1.071x (target <= 1.1x: PASS" in lines[3]
    assert "stratified / uniform" in lines[4] and "1.500x" in lines[4] and "FAIL" in lines[4]
    assert "per / uniform" in lines[5] and "1.304x (target <= 1.1x: FAIL" in lines[5]
    assert "memory uniform" in lines[6] and "PASS" in lines[6]


def test_where_auto_is_float32_the_default_rows_stand_for_the_float32_ones():
    from bench.harness import float32_stand_ins
    from ddpg.algorithm.device import bf16_products_available

    both = float32_stand_ins(["ddpg-tui", "ddpg-tui-float32", "sb3"])
    assert both == ({} if bf16_products_available() else {"ddpg-tui-float32": "ddpg-tui"})
    assert float32_stand_ins(["ddpg-tui-float32", "sb3"]) == {}  # asked for alone, it runs
    rows = [_row("uniform", "ddpg-tui", 200.0), _row("uniform", "sb3", 100.0)]
    report = Report(rows, [], FULL, Settings(), {}, "x", 0.0, 1.0, [], stand_ins={"ddpg-tui-float32": "ddpg-tui"})
    (float32,) = [line for line in report.ratio_lines() if line.startswith("steps/s ddpg-tui-float32 / sb3")]
    assert "2.00x (target >= 2.2x: FAIL" in float32 and "the ddpg-tui rows, float32 on this CPU" in float32
    assert "its rows stand for ddpg-tui-float32, which is not timed again" in report.markdown()


def test_array_bytes_counts_storage_and_sampler():
    from ddpg.strategies.make_buffer import make_buffer

    uniform = make_buffer({"kind": "uniform"}, 1000, 24, 4)
    assert array_bytes(uniform) == raw_bytes(1000, 24, 4)
    softmax = make_buffer({"kind": "softmax"}, 1000, 24, 4)
    assert array_bytes(softmax) > raw_bytes(1000, 24, 4) + 1000 * 8  # the tree's internal nodes, 2 x 8 bytes a slot


def test_big_rows_mark_memory_and_sampling_against_uniform():
    def big(strategy, ratio, sample_us, step_ms):
        return {"env": "BipedalWalker-v3", "strategy": strategy, "buffer": 10_000_000, "memory": {"ratio": ratio},
                "sample_us": sample_us, "write_s": 1.0, "write_mb": 2062.0, "next_write_s": 0.1,
                "next_write_mb": 14.0, "gap": 2000, "read_s": 3.0, "disk_mb": 2062.0, "step_ms": step_ms}

    rows = [big("uniform", 1.001, 100.0, 6.0), big("softmax", 1.12, 300.0, 6.9), big("per", 1.05, 110.0, 6.3),
            {"env": "BipedalWalker-v3", "strategy": "stratified", "buffer": 10_000_000, "error": "killed"}]
    lines = Report([], [], FULL, Settings(), {}, "x", 0.0, 1.0, [], [], rows).ratio_lines()
    assert "memory uniform, 10,000,000 BipedalWalker-v3 transitions: 1.001x raw (target <= 1.1x: PASS)" in lines
    assert "memory softmax, 10,000,000 BipedalWalker-v3 transitions: 1.120x raw (target <= 1.1x: FAIL)" in lines
    (softmax,) = [line for line in lines if line.startswith("sample(256) cost softmax")]
    assert "3.00x (target <= 1.2x: FAIL" in softmax
    (per,) = [line for line in lines if line.startswith("sample(256) cost per")]
    assert "1.10x (target <= 1.2x: PASS" in per
    (softmax_step,) = [line for line in lines if line.startswith("step time softmax / uniform")]
    assert "buffer 10,000,000 (full): 1.150x (target <= 1.1x: FAIL; 6.90 ms against 6.00 ms" in softmax_step
    (per_step,) = [line for line in lines if line.startswith("step time per / uniform")]
    assert "1.050x (target <= 1.1x: PASS" in per_step
    assert not any("stratified" in line for line in lines)  # a failed row gives no line


def test_store_rows_mark_their_targets_in_the_report():
    store = Store(Path("runs"), "sweep-x", 2_000, 500, 360, 12, 20.0)
    timings = [Timing("python -c 'import app.cli'", [], [0.5]), Timing("ddpg-tui runs", [], [0.8, 0.9, 1.4], 1.0),
               Timing("ddpg-tui compare SWEEP_ID", [], [11.0, 12.0, 9.0], 10.0)]
    result = Result(store, timings, ["CREATE INDEX runs_by_created ON runs (created_at, run_id)"])
    report = Report([], [], FULL, Settings(), {}, "x", 0.0, 1.0, [], [], store=result)
    runs, compare = report.ratio_lines()
    assert "2,000 runs x 500 episodes, ddpg-tui runs: 0.90 s wall (target <= 1 s: PASS" in runs
    assert "ddpg-tui compare SWEEP_ID: 11.00 s wall (target <= 10 s: FAIL" in compare
    text = report.markdown()
    assert "| `ddpg-tui runs` | 0.90 | 0.80-1.40 |  | <= 1 s |" in text
    assert "| `python -c 'import app.cli'` | 0.50 |" in text
    assert "- `CREATE INDEX runs_by_created ON runs (created_at, run_id)`" in text
    assert text.index("## Run store at scale") < text.index("## Ratios against the targets") < text.index(runs)


@pytest.mark.slow
def test_bench_only_store_times_the_commands_on_a_generated_store():
    report = ROOT / "BENCHMARKS.md"
    before = report.read_bytes()
    proc = run_cli("bench", "--only", "store", "--runs", "30", "--episodes", "12", "--seeds", "2",
                   "--store-repeats", "1", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert report.read_bytes() == before  # --only writes no report unless --out says where
    assert "wrote 30 runs x 12 episodes" in proc.stderr
    assert "24 of them one sweep of the grid `seed-figure1` (12 configurations x 2 seeds" in proc.stdout
    times = dict(re.findall(r"^\| `(.+?)` \| ([\d.]+) \|", proc.stdout, flags=re.M))
    assert set(times) == {"python -c 'import app.cli'", "ddpg-tui --version", "ddpg-tui runs", "ddpg-tui runs --all",
                          "ddpg-tui runs --json", "ddpg-tui compare SWEEP_ID (24 runs)",
                          "ddpg-tui compare SWEEP_ID --png --csv (24 runs)"}, proc.stdout
    assert all(float(v) > 0 for v in times.values()) and "failed" not in proc.stdout  # every command ran, exit 0
    assert "CREATE INDEX runs_by_created ON runs (created_at, run_id)" in proc.stdout


def test_float32_profile_splits_a_step_into_its_update_and_the_products_floor():
    proc = subprocess.run([sys.executable, "-m", "bench.float32_profile", "Pendulum-v1", "--steps", "100"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    found = re.search(r"a step ([\d.]+) ms of CPU time, its update ([\d.]+) ms .*products alone ([\d.]+) ms "
                      r"\(([\d.]+) GFLOP/s\), (\d+)% of the update", proc.stdout)
    assert found, proc.stdout
    step, update, products, gflops, share = map(float, found.groups())
    assert 0 < products < update < step and gflops > 1  # the floor lies inside the update inside the step
    assert abs(share - 100 * products / update) <= 1  # printed from unrounded times

    found = re.search(r"products as it runs them ([\d.]+) ms \(the (\d+) large ([\d.]+) ms, the (\d+) small "
                      r"([\d.]+) ms\), everything else (-?[\d.]+) ms: at most (\d+) steps/s", proc.stdout)
    assert found, proc.stdout
    in_situ, large_calls, large, small_calls, small, rest, steps_per_s = map(float, found.groups())
    # Every update makes the ten large products (ddpg/algorithm/fused.py) and the small first- and
    # last-layer ones; they are the update's, timed where ddpg.algorithm.stacked makes them.
    assert large_calls == 10 and small_calls >= 10
    assert 0 < small < large and in_situ == pytest.approx(large + small, abs=0.011)
    assert rest == pytest.approx(update - in_situ, abs=0.011)
    assert steps_per_s == pytest.approx(1e3 / (in_situ + step - update), rel=0.02)


def test_descent_floor_splits_a_find_into_its_numpy_calls_against_uniform():
    proc = subprocess.run([sys.executable, "-m", "bench.descent_floor", "--capacity", "50000", "--reps", "200"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    found = re.search(r"find\(290\) ([\d.]+) us = top search ([\d.]+) \+ (\d+) levels x ([\d.]+) us .* leaves "
                      r"([\d.]+) -> ([\d.]+) us of numpy calls; uniform's sample\(256\) ([\d.]+) us: .* at least "
                      r"([\d.]+)x", proc.stdout)
    assert found, proc.stdout
    find, top, levels, level, leaves, floor, uniform, ratio = map(float, found.groups())
    assert levels == 5  # 50,000 leaves: a top of 782 nodes, then five stored levels
    assert 0 < top and 0 < level and 0 < leaves and uniform > 0
    # from the printed parts, each rounded to 0.05: the level's rounding counts once a level
    assert floor == pytest.approx(top + levels * level + leaves, abs=0.05 * (levels + 2) + 0.01)
    assert ratio == pytest.approx((uniform + floor) / uniform, abs=0.02)


def test_thin_products_prints_both_forms_per_shape_and_the_update_with_each():
    proc = subprocess.run([sys.executable, "-m", "bench.thin_products", "--members", "2", "--columns", "1", "4",
                           "--env", "Pendulum-v1", "--population", "2", "--scale", "0.02", "--rounds", "1"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    shapes = re.findall(r"^K=(\d+) +N=(\d+) +(.+)$", proc.stdout, flags=re.M)
    assert [(k, n) for k, n, _ in shapes] == [("2", "1"), ("2", "4")], proc.stdout
    for *_, cells in shapes:  # forward, weight gradient, input gradient: plain -> product each
        assert len(re.findall(r"([\d.]+) -> +([\d.]+)", cells)) == 3, cells
    updates = re.findall(r"^Pendulum-v1 +(ddpg|td3) +K=(\d+) +([\d.]+) -> +([\d.]+) \(([\d.]+)x\)$",
                         proc.stdout, flags=re.M)
    assert [(a, k) for a, k, *_ in updates] == [("ddpg", "1"), ("td3", "1"), ("ddpg", "2")], proc.stdout
    for *_, plain, thin, ratio in updates:
        assert float(plain) > 0 and float(ratio) == pytest.approx(float(thin) / float(plain), abs=0.002)


# -- TD3 rows ---------------------------------------------------------------------------------
TD3_IMPLS = ["ddpg-tui-td3", "ddpg-tui-td3-float32", "sb3-td3", "cleanrl-td3"]


def test_the_td3_rows_are_planned_beside_sb3s_td3_in_every_mode():
    from bench.harness import QUICK, asked_impls
    from bench.settings import STRATEGIES

    full = plan(FULL, asked_impls(FULL, None), list(STRATEGIES))
    td3 = {(r.env, r.buffer, r.impl) for r in full if r.impl in TD3_IMPLS}
    assert td3 == {(env, buffer, impl) for env in FULL.envs for buffer in FULL.buffers for impl in TD3_IMPLS}
    assert {r.strategy for r in full if r.impl in TD3_IMPLS} == {"uniform"}
    keys = [(r.env, r.buffer, r.impl) for r in full]
    for env in FULL.envs:  # the target's pair runs side by side
        for buffer in FULL.buffers:
            assert keys.index((env, buffer, "sb3-td3")) - keys.index((env, buffer, "ddpg-tui-td3-float32")) == 1
            assert keys.index((env, buffer, "sb3-td3")) - keys.index((env, buffer, "ddpg-tui-td3")) == 2
    # --quick: the pair of the targets (float32, and "auto"), at 10^6 only; CleanRL's when named
    quick = plan(QUICK, asked_impls(QUICK, None), list(STRATEGIES))
    assert {(r.buffer, r.impl) for r in quick if r.impl in TD3_IMPLS} == {
        (1_000_000, "ddpg-tui-td3"), (1_000_000, "ddpg-tui-td3-float32"), (1_000_000, "sb3-td3")}
    named = plan(QUICK, asked_impls(QUICK, ["cleanrl-td3"]), ["uniform"])
    assert [(r.buffer, r.impl) for r in named] == [(1_000_000, "cleanrl-td3")]


def _tiny_td3_case(impl, settings=None):
    return Case("Pendulum-v1", "uniform", 1000, impl, prefill=1000, skip=50, window=50,
                settings=settings or Settings(warmup=300))


def _in_one_thread(measure, case):
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the worker does: more threads on a busy machine crawl
    try:
        return measure(case, 1)
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("impl, bf16_allowed", [("ddpg-tui-td3", True), ("ddpg-tui-td3-float32", False)])
def test_the_ddpg_tui_td3_rows_train_fused_td3(impl, bf16_allowed, monkeypatch):
    from bench.impls import IMPLS
    from ddpg.algorithm.device import bf16_products_available
    from ddpg.algorithm.fused_td3 import FusedTD3
    from ddpg.run import trainer

    made = []

    class Recorded(trainer.Trainer):
        def __init__(self, config, *args, **kwargs):
            super().__init__(config, *args, **kwargs)
            made.append(self)

    monkeypatch.setattr(trainer, "Trainer", Recorded)
    case = _tiny_td3_case(impl, Settings(warmup=300, policy_noise=0.3, noise_clip=0.4, policy_delay=3))  # not defaults
    rates = _in_one_thread(IMPLS[impl].measure, case)
    assert 0 < rates["sps"] < math.inf and 0 < rates["cpu_sps"] < math.inf
    (run,) = made
    agent, s = run.config.agent, case.settings
    assert (agent.algorithm, agent.resolved_implementation) == ("td3", "fused")
    assert (agent.policy_noise, agent.noise_clip, agent.policy_delay) == (s.policy_noise, s.noise_clip, s.policy_delay)
    assert isinstance(run.agent.fused, FusedTD3)
    assert run.agent.fused.actor.bf16_hidden == (bf16_allowed and bf16_products_available())


def test_sb3s_td3_is_set_to_the_settings_of_the_ddpg_tui_td3_row():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise
    from torch import nn

    from bench.impls import ddpg_tui_config, sb3_model

    # every value away from SB3's TD3 defaults, so that one left to its default shows
    settings = Settings(hidden=(64, 32), batch_size=64, lr=2e-4, noise_sigma=0.15, warmup=300, tau=0.01,
                        gamma=0.95, policy_noise=0.3, noise_clip=0.4, policy_delay=3)
    case = _tiny_td3_case("sb3-td3", settings)
    model = sb3_model(case, "td3")
    ours = ddpg_tui_config(_tiny_td3_case("ddpg-tui-td3", settings), 1, algorithm="td3")
    agent = ours.agent
    assert type(model) is TD3 and model.policy.critic.n_critics == 2
    assert model.learning_rate == agent.actor_lr == agent.critic_lr
    assert model.actor.optimizer.param_groups[0]["lr"] == model.critic.optimizer.param_groups[0]["lr"] == agent.actor_lr
    assert (model.batch_size, model.tau, model.gamma) == (agent.batch_size, agent.tau, agent.gamma)
    assert (model.train_freq.frequency, model.train_freq.unit.value, model.gradient_steps) == (1, "step", 1)
    assert (model.policy_delay, model.target_policy_noise, model.target_noise_clip) == (
        agent.policy_delay, agent.policy_noise, agent.noise_clip)
    assert (model.buffer_size, model.learning_starts) == (ours.buffer.size, ours.train.warmup_steps)
    noise = model.action_noise
    assert isinstance(noise, NormalActionNoise) and agent.noise.kind == "gaussian"
    assert list(noise._mu) == [0.0] and list(noise._sigma) == [agent.noise.sigma]
    widths = lambda net: [m.out_features for m in net.modules() if isinstance(m, nn.Linear)][:-1]  # noqa: E731
    assert widths(model.actor) == widths(model.critic.qf0) == widths(model.critic.qf1) == agent.hidden == [64, 32]


def test_the_sb3_td3_row_times_sb3s_td3(monkeypatch):
    pytest.importorskip("stable_baselines3")
    from bench import impls

    made = []
    sb3_model = impls.sb3_model
    monkeypatch.setattr(impls, "sb3_model", lambda case, algorithm="ddpg": made.append(algorithm) or
                        sb3_model(case, algorithm))
    rates = _in_one_thread(impls.IMPLS["sb3-td3"].measure, _tiny_td3_case("sb3-td3"))
    assert made == ["td3"] and 0 < rates["sps"] < math.inf


def test_the_cleanrl_style_td3_updates_two_critics_every_step_and_the_actor_every_second(monkeypatch):
    import torch

    from bench import cleanrl_td3

    steps = []

    class Counted(torch.optim.Adam):
        def step(self, *args, **kwargs):
            steps.append(sum(p.numel() for group in self.param_groups for p in group["params"]))
            return super().step(*args, **kwargs)

    monkeypatch.setattr(torch.optim, "Adam", Counted)
    s = Settings(hidden=(16, 16), batch_size=8, warmup=20)
    cleanrl_td3.train("Pendulum-v1", s, 100, 30, clock={})  # 10 updated steps: 21..30
    critic = (3 + 1) * 16 + 16 + 16 * 16 + 16 + 16 + 1  # Pendulum: obs 3, act 1
    actor = 3 * 16 + 16 + 16 * 16 + 16 + 16 + 1
    assert steps.count(2 * critic) == 10 and steps.count(actor) == 5 and len(steps) == 15


def _td3_rows(bf16):
    auto = 300.0 if bf16 else 160.0  # "auto" is float32 where the CPU has no bfloat16 products
    rows = [_row("uniform", "ddpg-tui-td3", auto), _row("uniform", "sb3-td3", 100.0),
            _row("uniform", "cleanrl-td3", 125.0)]
    return rows + ([_row("uniform", "ddpg-tui-td3-float32", 140.0)] if bf16 else [])


def test_td3_ratio_lines_against_sb3_at_float32_and_with_bfloat16_products():
    stand_in = {"ddpg-tui-td3-float32": "ddpg-tui-td3"}
    report = Report(_td3_rows(False), [], FULL, Settings(), {}, "x", 0.0, 1.0, [], stand_ins=stand_in)
    float32, bf16, cleanrl = report.ratio_lines()
    assert float32.startswith("steps/s ddpg-tui-td3-float32 / sb3-td3, Pendulum-v1, uniform, buffer 1,000,000: "
                              "1.60x (target >= 1.5x: PASS;") and "the ddpg-tui-td3 rows, float32 on this CPU" in float32
    assert bf16.startswith("steps/s ddpg-tui-td3 / sb3-td3 with bfloat16 products, Pendulum-v1, uniform, buffer "
                           "1,000,000: not measured, this CPU has no native bfloat16 products")
    assert "target >= 2.5x, not judged" in bf16 and not re.search(r"\d\.\d\dx", bf16)  # no number
    assert cleanrl.startswith("steps/s ddpg-tui-td3-float32 / cleanrl-td3, Pendulum-v1") and "1.28x (no target" in cleanrl
    text = report.markdown()
    assert f"- {float32}" in text and f"- {bf16}" in text
    assert "two critics, target policy noise 0.2 clipped to 0.5" in text and "once per 2 critic updates" in text

    native = Report(_td3_rows(True), [], FULL, Settings(), {}, "x", 0.0, 1.0, [], bf16_products=True)
    float32, bf16, cleanrl = native.ratio_lines()
    assert "ddpg-tui-td3-float32 / sb3-td3" in float32 and "1.40x (target >= 1.5x: FAIL" in float32
    assert bf16.startswith("steps/s ddpg-tui-td3 / sb3-td3 with bfloat16 products, Pendulum-v1, uniform, "
                           "buffer 1,000,000: 3.00x (target >= 2.5x: PASS;")
    assert "1.12x (no target" in cleanrl


def test_lap_step_time_is_marked_against_uniform_at_a_buffer_of_10_6():
    rows = [_row("uniform", "ddpg-tui", 200.0), _row("lap", "ddpg-tui", 190.0),
            _row("uniform", "ddpg-tui", 200.0, buffer=10_000), _row("lap", "ddpg-tui", 100.0, buffer=10_000)]
    lines = Report(rows, [], FULL, Settings(), {}, "x", 0.0, 1.0, []).ratio_lines()
    assert any(line.startswith("step time lap / uniform, ddpg-tui, Pendulum-v1, buffer 1,000,000: 1.053x "
                               "(target <= 1.1x: PASS") for line in lines), lines
    assert any(line.startswith("step time lap / uniform, ddpg-tui, Pendulum-v1, buffer 10,000: 2.000x (no target")
               for line in lines), lines
    from ddpg import strategies

    if "lap" in strategies.kinds():  # registered: the bench measures it as it does every strategy
        assert ("Pendulum-v1", 1_000_000, "lap") in {(r.env, r.buffer, r.strategy) for r in plan(FULL, ["ddpg-tui"],
                                                                                                 ["uniform", "lap"])}


TINY_TD3 = [*TINY[:TINY.index("--memory-size")], "--memory-size", "0", "--population", "0", "--big-size", "0",
            "--runs", "0"]


@pytest.mark.slow
def test_bench_measures_the_td3_rows_and_reports_their_ratios(tmp_path):
    import importlib.util

    out = tmp_path / "BENCH.md"
    impls = [arg for impl in TD3_IMPLS for arg in ("--impl", impl)]
    proc = run_cli("bench", *TINY_TD3, *impls, "--json", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    sb3 = importlib.util.find_spec("stable_baselines3") is not None
    from bench.harness import float32_stand_ins

    stand_ins = float32_stand_ins(TD3_IMPLS)
    measured = {i for i in TD3_IMPLS if i not in stand_ins and (sb3 or i != "sb3-td3")}
    assert {r["impl"] for r in rows} == measured
    assert all(0 < r["sps"] < math.inf and r["cpu_sps"] > 0 and r["peak_mb"] > 0 for r in rows)
    text = out.read_text()
    assert "| Pendulum-v1 | uniform | 1,000 | ddpg-tui-td3 |" in text and "| Pendulum-v1 | uniform | 1,000 | cleanrl-td3 |" in text
    assert "steps/s ddpg-tui-td3-float32 / cleanrl-td3, Pendulum-v1, uniform, buffer 1,000: " in text
    if not sb3:  # an optional dependency: its rows are skipped, and the report says so
        assert "Not installed, so not measured: sb3-td3" in text and "/ sb3-td3" not in text
        return
    assert "| Pendulum-v1 | uniform | 1,000 | sb3-td3 |" in text
    assert re.search(r"steps/s ddpg-tui-td3-float32 / sb3-td3, Pendulum-v1, uniform, buffer 1,000: [\d.]+x \(target "
                     r">= 1.5x: (PASS|FAIL)", text)
    bf16 = "steps/s ddpg-tui-td3 / sb3-td3 with bfloat16 products, Pendulum-v1, uniform, buffer 1,000: "
    assert bf16 + ("not measured, this CPU has no native bfloat16 products" if stand_ins else "") in text


# -- thread-scaling rows ----------------------------------------------------------------------
def test_the_thread_rows_are_planned_after_the_other_rows_of_pendulum_at_10_6():
    import os
    from dataclasses import replace

    from bench.harness import QUICK

    rows = plan(QUICK, ["ddpg-tui", "sb3", "cleanrl"], ["uniform", "softmax"], {"ddpg-tui": 3, "sb3": 5})
    cores = os.cpu_count()
    threaded = [(r.env, r.strategy, r.buffer, r.impl, r.threads) for r in rows if r.threads is not None]
    assert threaded == [("Pendulum-v1", "uniform", 1_000_000, impl, n)
                        for impl, default in (("ddpg-tui", 3), ("sb3", 5)) for n in sorted({1, 2, cores, default})]
    at = next(i for i, r in enumerate(rows) if r.threads)  # a group of their own, after 10^6's others
    assert [r.buffer for r in rows[:at]][-4:] == [1_000_000] * 4 and all(r.threads for r in rows[at:])
    full = plan(FULL, ["ddpg-tui", "cleanrl"], ["uniform"], {"ddpg-tui": 2, "sb3": 2})
    assert {(r.env, r.buffer, r.impl) for r in full if r.threads} == {("Pendulum-v1", 1_000_000, "ddpg-tui")}
    assert full[-1].env == "BipedalWalker-v3"  # the next env's rows follow them
    assert not any(r.threads for r in plan(FULL, ["cleanrl"], ["uniform"], {"ddpg-tui": 2, "sb3": 2}))
    assert not any(r.threads for r in plan(replace(FULL, envs=("BipedalWalker-v3",)), ["ddpg-tui"], ["uniform"],
                                           {"ddpg-tui": 2}))
    assert not any(r.threads for r in plan(FULL, ["ddpg-tui", "sb3"], ["uniform"]))  # no defaults: none


def test_the_default_thread_counts_are_autos_and_torchs_in_a_fresh_process(monkeypatch):
    from bench.harness import default_threads
    from ddpg.run.threads import resolve_threads

    monkeypatch.delenv("OMP_NUM_THREADS")
    found = default_threads(Settings())
    assert found["ddpg-tui"] == resolve_threads("auto", [256, 256]) and found["sb3"] >= 1
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # caps "auto" and sets torch's default, in the fresh process too
    assert default_threads(Settings()) == {"ddpg-tui": 1, "sb3": 1}


def test_bench_plans_the_thread_rows_unless_told_not_to_and_prints_them(tmp_path, monkeypatch, capsys):
    from bench import harness

    planned = []
    monkeypatch.setattr(harness, "measure_rows", lambda rows, *args: planned.append(rows))
    monkeypatch.setattr(harness, "default_threads", lambda settings: {"ddpg-tui": 3, "sb3": 5})
    small = ["--env", "Pendulum-v1", "--buffer", "1000000", "--strategy", "uniform", "--memory-size", "0",
             "--population", "0", "--big-size", "0", "--runs", "0", "--threads", "4", "--out", str(tmp_path / "B.md")]
    assert harness.main([*small, "--impl", "ddpg-tui", "--impl", "cleanrl", "--json"]) == 0
    counts = harness.thread_counts(3)
    assert [(r.impl, r.threads) for r in planned[-1]] == [("ddpg-tui", None), ("cleanrl", None),
                                                          *[("ddpg-tui", n) for n in counts]]
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["impl"], r["threads"]) for r in printed] == [("ddpg-tui", 4), ("cleanrl", 4),
                                                            *[("ddpg-tui", n) for n in counts]]
    assert harness.main([*small, "--impl", "ddpg-tui", "--no-thread-rows"]) == 0
    assert [(r.impl, r.threads) for r in planned[-1]] == [("ddpg-tui", None)]
    assert harness.main([*small, "--impl", "cleanrl"]) == 0
    assert [(r.impl, r.threads) for r in planned[-1]] == [("cleanrl", None)]


def test_a_thread_row_runs_at_its_own_count_and_fails_at_another(monkeypatch):
    from dataclasses import replace

    from bench import harness

    jobs = []
    monkeypatch.setattr(harness, "run_job", lambda job: jobs.append(job["threads"]) or
                        {"sps": 100.0, "cpu_sps": 90.0, "peak_mb": 300.0, "threads": 2})
    rows = [Row("Pendulum-v1", "uniform", 1000, "ddpg-tui"), Row("Pendulum-v1", "uniform", 1000, "ddpg-tui", 2),
            Row("Pendulum-v1", "uniform", 1000, "ddpg-tui", 1)]
    harness.measure_rows(rows, replace(FULL, repeats=1), Settings(), 2, log=lambda line: None)
    assert jobs == [2, 2, 1]  # --threads 2 for the ordinary row
    assert [r.error for r in rows] == [None, None, "ran with 2 torch threads, not 1"]


def _thread_rows(ddpg_tui_2):
    """Thread rows first: the ordinary rows' ratios must not take them."""
    return [_row("uniform", "ddpg-tui", [200.0, 100.0, 150.0], threads=1),
            _row("uniform", "ddpg-tui", ddpg_tui_2, threads=2),
            _row("uniform", "sb3", [100.0, 50.0, 80.0], threads=1),
            _row("uniform", "sb3", [130.0, 65.0, 104.0], threads=2),
            _row("uniform", "ddpg-tui", [300.0] * 3), _row("uniform", "sb3", [100.0] * 3)]


def test_the_thread_ratio_lines_mark_ddpg_tuis_auto_count_against_one_thread():
    at = "Pendulum-v1, uniform, buffer 1,000,000"
    # repeats' own ratios 1.6, 1.7, 1.5: median 1.6, passes; the medians' ratio, 225 / 150, would not
    report = Report(_thread_rows([320.0, 170.0, 225.0]), [], FULL, Settings(), {}, "x", 0.0, 1.0, [],
                    thread_defaults={"ddpg-tui": 2, "sb3": 2})
    ours, auto, defaults, sb3_scaling = report.ratio_lines()
    assert ours.startswith(f"steps/s ddpg-tui / sb3, {at}: 3.00x")  # the ordinary rows
    assert auto.startswith(f"steps/s ddpg-tui 2 threads / 1 thread, {at}: 1.60x (target >= 1.5x: PASS; "
                           "repeats 1.50-1.70, medians' ratio 1.50x")
    assert defaults.startswith(f"steps/s ddpg-tui default (auto: 2 threads) / sb3 default (2 threads), {at}: "
                               "2.46x (no target; repeats 2.16-2.62")
    assert sb3_scaling.startswith(f"steps/s sb3 2 threads / 1 thread, {at}: 1.30x (no target;")

    slow = Report(_thread_rows([260.0, 130.0, 195.0]), [], FULL, Settings(), {}, "x", 0.0, 1.0, [],
                  thread_defaults={"ddpg-tui": 2, "sb3": 2})
    (auto,) = [line for line in slow.ratio_lines() if line.startswith("steps/s ddpg-tui 2 threads / 1 thread")]
    assert ": 1.30x (target >= 1.5x: FAIL;" in auto

    one_core = Report(_thread_rows([320.0, 170.0, 225.0]), [], FULL, Settings(), {}, "x", 0.0, 1.0, [],
                      thread_defaults={"ddpg-tui": 1, "sb3": 1})
    lines = one_core.ratio_lines()
    assert (f"steps/s ddpg-tui 1 thread / 1 thread, {at}: not compared (no target: auto resolves to 1 thread here)"
            in lines)
    assert not any("target >= 1.5x" in line for line in lines)
    (scaling,) = [line for line in lines if line.startswith("steps/s ddpg-tui 2 threads / 1 thread")]
    assert "1.60x (no target;" in scaling


def test_the_threads_section_tables_the_thread_rows_against_one_thread():
    report = Report(_thread_rows([320.0, 170.0, 225.0]), [], FULL, Settings(), {}, "x", 0.0, 1.0, [],
                    thread_defaults={"ddpg-tui": 2, "sb3": 4})
    text = report.markdown()
    assert text.index("## Steps per second") < text.index("## Threads") < text.index("## Ratios against the targets")
    assert "| env | buffer | impl | torch threads | steps/s | min-max | steps per CPU s | / 1 thread |" in text
    assert "| Pendulum-v1 | 1,000,000 | ddpg-tui | 1 | 150.0 | 100-200 | 150.0 | 1.00x |" in text
    assert "| Pendulum-v1 | 1,000,000 | ddpg-tui | 2 | 225.0 | 170-320 | 225.0 | 1.60x |" in text
    assert "| Pendulum-v1 | 1,000,000 | sb3 | 2 | 104.0 | 65-130 | 104.0 | 1.30x |" in text
    assert text.count("| Pendulum-v1 | uniform | 1,000,000 | ddpg-tui |") == 1  # the table above: the ordinary row
    assert "`train.threads = \"auto\"` resolves on this machine to 2 threads" in text
    assert "SB3's default uses every core: torch's default thread count, 4 threads here" in text


def test_the_memory_rows_count_the_compiled_loops_apart_from_the_buffer():
    """numba and LLVM take ~120 MB in a process whatever the buffer: loaded before the
    baseline, they are reported apart and stay out of the buffer's RSS growth."""
    from ddpg.buffers import compiled

    if compiled._build() is None:
        pytest.skip("numba is not installed")
    code = "import json; from bench import memory; print(json.dumps(memory.measure('Pendulum-v1', 5000, 'per')))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    row = json.loads(proc.stdout.splitlines()[-1])
    assert row["loops_mb"] > 30  # numba's import alone is ~55 MB
    assert row["rss_growth_mb"] < 10  # 5,000 Pendulum transitions are 0.2 MB raw
