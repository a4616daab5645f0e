"""``python -m bench`` from the repository root; ``ddpg-tui bench`` starts it the same way
(app/bench_launcher.py), naming itself and the directory it was given in."""

import os

from bench.harness import main

# sys.path[0] is the checkout, an absolute path: bench's later imports still resolve from there.
os.chdir(os.environ.pop("DDPG_TUI_BENCH_CWD", None) or os.curdir)
raise SystemExit(main(prog=os.environ.pop("DDPG_TUI_BENCH_PROG", None) or "python -m bench"))
