#!/usr/bin/env python3
"""Paired changes in a sweep: each group against a base group, seed by seed.

Runs with the same seed share the specimen, so the per-seed ratio removes most of the
seed-to-seed scatter that the group means in sweep.md carry. Standard library only.

    python3 pipelines/paired.py runs/itz/sweep.csv itz.preset table2

prints a Markdown table: for every other value of the axis, the mean and sample standard
deviation over the shared seeds of 100 (x / x_base - 1) for peak stress, E and the cracks at
the end of each stage (seeds whose base count is 0 are left out of that column).
"""
import csv
import statistics
import sys


def main(path, axis, base_value):
    rows = list(csv.DictReader(open(path, newline="")))
    if not rows:
        sys.exit(f"{path}: no runs")
    if axis not in rows[0]:
        sys.exit(f"{path}: no column {axis!r}")
    cols = ["peak_stress_mpa", "youngs_modulus_gpa"]
    cols += [c for c in rows[0] if c.startswith("cracks_total@")]
    groups = {}
    for r in rows:
        groups.setdefault(r[axis], {})[r["seed"]] = r
    if base_value not in groups:
        sys.exit(f"{path}: no runs with {axis} = {base_value!r}")
    base = groups[base_value]
    print(f"| {axis} | seeds | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for value, runs in groups.items():
        if value == base_value:
            continue
        seeds = sorted(set(runs) & set(base), key=int)
        cells = []
        for c in cols:
            d = [
                100.0 * (float(runs[s][c]) / float(base[s][c]) - 1.0)
                for s in seeds
                if runs[s][c] and base[s][c] and float(base[s][c]) != 0.0
            ]
            if not d:
                cells.append("-")
            elif len(d) == 1:
                cells.append(f"{d[0]:+.1f} %")
            else:
                cells.append(f"{statistics.mean(d):+.1f} +- {statistics.stdev(d):.1f} %")
        print(f"| {value} | {len(seeds)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit("usage: paired.py SWEEP.csv AXIS BASE_VALUE")
    main(*sys.argv[1:])
