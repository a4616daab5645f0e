"""The report's first claim, large buffer better than small, strategy by strategy: for each
strategy the large-buffer configuration against the small-buffer one of the same sweep,
with ``ddpg-tui compare``'s statistics. Writes one CSV row per strategy and metric.

    python docs/results/buffer_pairs.py SWEEP_ID RUNS_DIR OUT.csv
"""

from __future__ import annotations

import csv
import sys

from app.compare import compare_groups
from app.store import RunStore
from app.sweeps.records import SweepRecords


def main(sweep_id: str, runs_dir: str, out: str) -> None:
    with RunStore(runs_dir, create=False) as store:
        groups, _ = SweepRecords(store).finished_groups(sweep_id)
        strategies = [name[3:] for name in groups if name.startswith("sb-")]
        rows = []
        for strategy in strategies:
            pair = {f"sb-{strategy}": groups[f"sb-{strategy}"], f"lb-{strategy}": groups[f"lb-{strategy}"]}
            comparison = compare_groups(store, pair, baseline=f"sb-{strategy}")
            large = comparison.rows[1]
            for metric, estimate, versus in (("final", large.final, large.final_vs_baseline),
                                             ("auc", large.auc, large.auc_vs_baseline)):
                small = comparison.rows[0].final if metric == "final" else comparison.rows[0].auc
                rows.append({"strategy": strategy, "metric": metric, "runs_small": comparison.rows[0].n_runs,
                             "runs_large": large.n_runs, "mean_small": round(small.mean, 2),
                             "mean_large": round(estimate.mean, 2),
                             "p_improvement": round(versus.p_improvement, 3),
                             "p_improvement_ci": f"[{versus.p_improvement_ci[0]:.2f}, {versus.p_improvement_ci[1]:.2f}]",
                             "welch_p": round(versus.welch.p, 4)})
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    for row in rows:
        print(row)


if __name__ == "__main__":
    main(*sys.argv[1:4])
