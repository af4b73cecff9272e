"""Per-rule times of a workflow run from its Snakemake benchmark files.

    .venv/bin/python bench/workflow_times.py [results/benchmarks]

Prints each rule's job count, total and largest wall time [s] and peak memory [MB], slowest
rules first (the benchmark file names are ``<rule>_<wildcards>.tsv``).
"""
import collections
import csv
import sys
from pathlib import Path

RULES = ["training_roads", "test_roads", "training_responses", "test_responses", "step_response",
         "train_narx", "train_lookahead", "train_linear", "train_table4", "reconstruct", "assess",
         "figure", "table", "compare", "report", "models_manifest"]


def rule_of(stem: str) -> str:
    for rule in sorted(RULES, key=len, reverse=True):
        if stem == rule or stem.startswith(rule + "_"):
            return rule
    return stem


def main():
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "results/benchmarks")
    stats = collections.defaultdict(lambda: [0, 0.0, 0.0, 0.0])
    for path in sorted(folder.glob("*.tsv")):
        with path.open() as fh:
            row = next(csv.DictReader(fh, delimiter="\t"))
        s = stats[rule_of(path.stem)]
        seconds = float(row["s"])
        mem = float(row["max_rss"]) if row.get("max_rss") not in (None, "", "NA", "-") else 0.0
        s[0] += 1
        s[1] += seconds
        s[2] = max(s[2], seconds)
        s[3] = max(s[3], mem)
    total = sum(v[1] for v in stats.values())
    print(f"{'rule':20s} {'jobs':>5s} {'total s':>9s} {'max s':>8s} {'max MB':>8s}")
    for rule, (n, tot, mx, mem) in sorted(stats.items(), key=lambda kv: -kv[1][1]):
        print(f"{rule:20s} {n:5d} {tot:9.1f} {mx:8.1f} {mem:8.0f}")
    print(f"{'all':20s} {sum(v[0] for v in stats.values()):5d} {total:9.1f}  (sum of job wall times)")


if __name__ == "__main__":
    main()
