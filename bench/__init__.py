"""Benchmark harness: training steps/s of ddpg-tui beside SB3 and CleanRL-style loops, DDPG and TD3.

Run ``python -m bench`` (or ``ddpg-tui bench``) from a source checkout; ``--help`` lists the
options. ``bench.harness`` plans and runs the rows, ``bench.impls`` holds the implementations
measured, ``bench.report`` writes BENCHMARKS.md.
"""
