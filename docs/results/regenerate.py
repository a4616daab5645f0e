"""Regenerate the tables of docs/results from each study's frozen numbers.

Each study folder holds ``runs.csv`` (one row a run: configuration, seed, run id, a column a
metric) and ``analysis.toml``, the questions asked of it: which configurations against which
baseline, on which metrics, with which primary test, equivalence margin and Holm family, and
when that was declared. This script judges them with the code ``ddpg-tui compare`` uses
(app.verdicts), writes each folder's ``tables.md`` and the blocks of README.md between
``<!-- table: SLUG/QUESTION -->`` and ``<!-- end table -->``. ``--check`` writes nothing and
exits 1 where a file would change: tests/test_results_frozen.py runs it in ``make test``.

    python docs/results/regenerate.py [--check]
"""

from __future__ import annotations

import csv
import math
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app import inference
from app.verdicts import Options, VersusBaseline, judge

HERE = Path(__file__).resolve().parent
METRIC_NAMES = {"final": "final", "auc": "AUC", "eval": "eval"}
TEST_NAMES = {"paired-t": "paired t", "wilcoxon": "Wilcoxon", "welch": "Welch"}
BLOCK = re.compile(r"(<!-- table: (?P<key>[\w./-]+) -->\n)(?P<body>.*?)(<!-- end table -->)", re.S)


@dataclass(frozen=True)
class Runs:
    values: dict[str, dict[str, np.ndarray]]  # metric -> configuration -> one value a run, by seed
    seeds: dict[str, list[int]]


def read_runs(path: Path) -> Runs:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    metrics = [k for k in rows[0] if k not in ("configuration", "seed", "run_id", "impl")]
    by_config: dict[str, list[dict[str, str]]] = {}
    for row in rows:
        by_config.setdefault(row["configuration"], []).append(row)
    values = {m: {c: np.array([float(r[m]) for r in rs]) for c, rs in by_config.items()} for m in metrics}
    return Runs(values, {c: [int(r["seed"]) for r in rs] for c, rs in by_config.items()})


# -- formatting -----------------------------------------------------------------------------------
def num(value: float, decimals: int = 1, sign: bool = False) -> str:
    if math.isnan(value):
        return "–"
    if math.isinf(value):
        return "+∞" if value > 0 else "−∞"
    text = f"{value:+,.{decimals}f}" if sign else f"{value:,.{decimals}f}"
    return text.replace("-", "−")


def pval(p: float) -> str:
    if math.isnan(p):
        return "–"
    if p >= 0.001:
        return f"{p:.3g}"
    mantissa, exponent = f"{p:.1e}".split("e")
    return f"{mantissa} × 10^{int(exponent)}"


def interval(v: VersusBaseline, decimals: int) -> str:
    return f"{num(v.diff_mean, decimals, True)} [{num(v.diff_ci[0], decimals, True)}, {num(v.diff_ci[1], decimals, True)}]"


# -- the questions ---------------------------------------------------------------------------------
def comparison_table(runs: Runs, q: dict) -> str:
    """One row per configuration x metric against its baseline, as compare judges them: one
    ``baseline`` for every configuration, or ``pairs`` of [configuration, baseline] judged as
    one family (``label`` names it)."""
    metrics = q["metrics"]
    pairs = {c: b for c, b in q["pairs"]} if "pairs" in q else {c: q["baseline"] for c in q["configurations"]}
    names = list(dict.fromkeys([*pairs.values(), *pairs]))
    values = {m: {n: runs.values[m][n] for n in names} for m in metrics}
    seeds = {n: runs.seeds[n] for n in names}
    margin = None if "margin" not in q else (float(q["margin"]), False)
    options = Options(primary_test=q.get("primary_test", "paired-t"), margin=margin, family=q.get("family", "metric"))
    judged = judge(values, seeds, pairs if "pairs" in q else q["baseline"], options, label=q.get("label"))
    decimals = q.get("decimals", 1)
    other = {"paired-t": "Wilcoxon", "wilcoxon": "paired t"}[options.primary_test]
    head = ["configuration", *(["baseline"] if "pairs" in q else []), "metric", "design, n", "Δ [95% CI]", "interval",
            f"p ({TEST_NAMES[options.primary_test]})", f"p ({other})", "Holm", "family",
            *(["TOST Holm"] if margin else []), "MDE", "wins", "verdict"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, base in pairs.items():
        for metric in metrics:
            v = judged.against[metric][name]
            wins = f"{v.wins}/{v.n_pairs}" if v.design == "paired" else "–"
            other_p = "–" if v.other is None else pval(v.other.p) + (" (!)" if v.tests_disagree else "")
            cells = [name, *([base] if "pairs" in q else []), METRIC_NAMES.get(metric, metric),
                     f"{v.design}, {v.n_pairs or sum(v.sizes)}", interval(v, decimals), v.interval, pval(v.p), other_p,
                     pval(v.p_holm), f"{v.family} ({v.family_size})", *([pval(v.p_equivalence_holm)] if margin else []),
                     num(v.mde, decimals), wins, f"**{v.verdict_text()}**"]
            lines.append("| " + " | ".join(cells) + " |")
    bases = list(dict.fromkeys(pairs.values()))
    base = "; ".join(f"{b}: " + ", ".join(f"{METRIC_NAMES.get(m, m)} {num(float(np.mean(runs.values[m][b])), decimals)}"
                                         for m in metrics) + f" ({len(runs.seeds[b])} runs)" for b in bases)
    lines += ["", f"Baseline means: {base}."]
    return "\n".join(lines) + "\n"


def blocks_table(studies: dict[str, Runs], q: dict) -> str:
    """The same comparison in blocks of seeds, each alone and pooled (the paired t test on each
    block's differences and on all of them), and the heterogeneity of each later block against
    the first (Welch's t test of one block's differences against the other's)."""
    decimals = q.get("decimals", 1)
    head = ["configuration", "metric", "block (seeds)", "n", "Δ [95% CI] (paired t)", "p", "wins"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    notes = []
    for name in q["configurations"]:
        for metric in q["metrics"]:
            blocks = []
            for slug in q["blocks"]:
                runs = studies[slug]
                if runs.seeds[name] != runs.seeds[q["baseline"]]:
                    raise SystemExit(f"{slug}: {name} and {q['baseline']} do not share their seeds in order")
                seeds = runs.seeds[name]
                d = runs.values[metric][name] - runs.values[metric][q["baseline"]]
                blocks.append((slug, f"{slug} ({min(seeds)}–{max(seeds)})", d))
            pooled = np.concatenate([d for _, _, d in blocks])
            for label, d in [*((label, d) for _, label, d in blocks), (f"pooled, {len(blocks)} blocks", pooled)]:
                t = inference.paired_t(d)
                lines.append(f"| {name} | {METRIC_NAMES.get(metric, metric)} | {label} | {len(d)} | "
                             f"{num(t.estimate, decimals, True)} [{num(t.low, decimals, True)}, {num(t.high, decimals, True)}] | "
                             f"{pval(t.p)} | {int((d > 0).sum())}/{len(d)} |")
            first_slug, _, first = blocks[0]
            for slug, _, d in blocks[1:]:
                het = inference.welch(d, first)
                notes.append(f"{name}, {METRIC_NAMES.get(metric, metric)}: {slug} against {first_slug}, Welch's t "
                             f"test of their differences: {num(het.estimate, decimals, True)} "
                             f"[{num(het.low, decimals, True)}, {num(het.high, decimals, True)}], p = {pval(het.p)}.")
    return "\n".join(lines) + "\n\nHeterogeneity between blocks:\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"


def rates_table(runs: Runs, q: dict) -> str:
    """Per configuration, how many runs show the event (a run's share above ``threshold``), with
    Clopper-Pearson's two-sided 95% interval and one-sided 95% upper bound."""
    head = ["configuration", "runs with it", "share", "95% interval (two-sided)", "95% upper bound (one-sided)"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name in q["configurations"]:
        shares = runs.values[q["metric"]][name]
        k, n = int((shares > q["threshold"]).sum()), len(shares)
        low, high = inference.clopper_pearson(k, n)
        upper = inference.clopper_pearson(k, n, side="upper")[1]
        lines.append(f"| {name} | {k} of {n} | {k / n:.2f} | [{low:.3f}, {high:.3f}] | {upper:.3f} |")
    return "\n".join(lines) + "\n"


def runs_to_bound(rate: float, confidence: float = 0.95) -> int:
    """Runs, none showing the event, whose one-sided Clopper-Pearson upper bound falls below ``rate``."""
    n = 1
    while inference.clopper_pearson(0, n, confidence, side="upper")[1] >= rate:
        n += 1
    return n


def plan_table(runs: Runs, q: dict) -> str:
    """Seeds a paired t test needs for each effect, from the pilot's spread of per-seed
    differences, at 0.05 / family size with 80% power; and for a rate, the runs that bound it."""
    decimals = q.get("decimals", 1)
    head = ["configuration", "metric", "pilot n", "sd of differences", "effect", "family", "seeds needed"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name in q["configurations"]:
        for metric in q["metrics"]:
            d = runs.values[metric][name] - runs.values[metric][q["baseline"]]
            sd = float(np.std(d, ddof=1))
            for effect in q["effects"]:
                needed = inference.seeds_needed(effect, sd, family_size=q["family_size"])
                lines.append(f"| {name} | {metric} | {len(d)} | {num(sd, decimals)} | {num(effect, decimals)} | "
                             f"{q['family_size']} | {needed:,} |")
    out = "\n".join(lines) + "\n"
    if "rates" in q:
        out += "\n" + "\n".join(f"- A rate of {r:.0%} is ruled out (one-sided 95%) by {runs_to_bound(r)} runs "
                                f"with none showing it." for r in q["rates"]) + "\n"
    return out


def listing_table(runs: Runs, q: dict) -> str:
    """Each run's numbers as they are, a row a run."""
    head = ["configuration", "seed", *q["columns"]]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, seeds in runs.seeds.items():
        for i, seed in enumerate(seeds):
            lines.append(f"| {name} | {seed} | " + " | ".join(num(runs.values[c][name][i]) for c in q["columns"]) + " |")
    return "\n".join(lines) + "\n"


KINDS = {"comparison": comparison_table, "rates": rates_table, "plan": plan_table, "listing": listing_table}


def tables(root: Path = HERE) -> dict[str, str]:
    """Every question of every study under ``root``: "SLUG/QUESTION" -> its Markdown table."""
    studies = {p.parent.name: read_runs(p) for p in sorted(root.glob("*/runs.csv"))}
    out = {}
    for path in sorted(root.glob("*/analysis.toml")):
        slug = path.parent.name
        for q in tomllib.loads(path.read_text(encoding="utf-8"))["question"]:
            if q["kind"] == "blocks":
                out[f"{slug}/{q['name']}"] = blocks_table(studies, q)
            else:
                out[f"{slug}/{q['name']}"] = KINDS[q["kind"]](studies[slug], q)
    return out


def rendered(all_tables: dict[str, str], root: Path = HERE) -> dict[Path, str]:
    """The text every generated file should have: each folder's tables.md, and README.md with its blocks."""
    files: dict[Path, list[str]] = {}
    for key, table in all_tables.items():
        slug, name = key.split("/")
        files.setdefault(root / slug / "tables.md", [f"# {slug}: generated by docs/results/regenerate.py from runs.csv"])
        files[root / slug / "tables.md"] += ["", f"## {name}", "", table.rstrip("\n")]
    out = {path: "\n".join(lines) + "\n" for path, lines in files.items()}
    readme = (root / "README.md").read_text(encoding="utf-8")

    def fill(match: re.Match) -> str:
        key = match["key"]
        if key not in all_tables:
            raise SystemExit(f"README.md: no table {key!r} (known: {', '.join(all_tables)})")
        return match.group(1) + all_tables[key] + match.group(4)

    out[root / "README.md"] = BLOCK.sub(fill, readme)
    return out


def stale_files(root: Path = HERE, write: bool = False) -> list[Path]:
    """The generated files under ``root`` whose text differs from what the frozen numbers give
    (rewritten where ``write``)."""
    stale = []
    for path, text in rendered(tables(root), root).items():
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            stale.append(path.relative_to(root))
            if write:
                path.write_text(text, encoding="utf-8")
    return stale


def main(argv: list[str]) -> int:
    check = "--check" in argv
    stale = stale_files(write=not check)
    if check and stale:
        print("out of date (run python docs/results/regenerate.py): " + ", ".join(map(str, stale)))
        return 1
    print(("checked " if check else "wrote ") + f"{len(stale) if not check else 'all'} file(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
