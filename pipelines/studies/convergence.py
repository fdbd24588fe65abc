#!/usr/bin/env python3
"""The resolution study's table: peak, E and crack densities per stage against the disk radius.

    python3 pipelines/studies/convergence.py runs/convergence runs/convergence-r0050

reads each sweep folder's sweep.csv (written by `analyze --sweep`) and each run's
specimen.json, groups the runs by mode (one mode per radius) and prints Markdown tables:
the means over the seeds (with the sample standard deviation where there are several) of the
peak, E, Poisson's ratio and the cracks at the end of each stage, as counts, per 1,000 bonds
and as crack length per area (each crack is one bond, about two mean radii long); then each
mode against the first listed seed by seed. Standard library only.
"""
import csv
import json
import statistics
import sys
from pathlib import Path

STAGES = ["I", "II", "III", "IV", "V"]


def load(folders):
    runs = []
    for folder in map(Path, folders):
        path = folder / "sweep.csv"
        if not path.is_file():
            sys.exit(f"{path}: not found (run `analyze --sweep {folder}` first)")
        for row in csv.DictReader(open(path, newline="")):
            spec_path = folder / row["id"] / "specimen.json"
            try:
                spec = json.load(open(spec_path))
            except (OSError, ValueError) as e:
                sys.exit(f"{spec_path}: {e}")
            r_mean = 0.5 * (spec["radius_min_mm"] + spec["radius_max_mm"])
            area = spec["width_mm"] * spec["height_mm"]
            run = {
                "mode": row["mode"],
                "seed": int(row["seed"]),
                "radius": r_mean,
                "particles": spec["particles"],
                "bonds": spec["contacts"],
                "peak": float(row["peak_stress_mpa"]),
                "E": float(row["youngs_modulus_gpa"]),
                "nu": float(row["poisson_ratio"]),
                "wall": float(row["wall_seconds"]),
            }
            for s in STAGES:
                n = float(row[f"cracks_total@{s}"])
                run[f"n{s}"] = n
                run[f"d{s}"] = 1000.0 * n / spec["contacts"]
                run[f"l{s}"] = n * 2.0 * r_mean / area
            runs.append(run)
    if not runs:
        sys.exit("no runs")
    return runs


def fmt(values, digits):
    m = statistics.fmean(values)
    if len(values) < 2:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} +- {statistics.stdev(values):.{digits}f}"


def main(folders):
    runs = load(folders)
    modes = []
    for r in runs:
        if r["mode"] not in modes:
            modes.append(r["mode"])
    groups = {m: [r for r in runs if r["mode"] == m] for m in modes}
    print("| mode | mean radius (mm) | seeds | particles | bonds | peak (MPa) | E (GPa) | Poisson |")
    print("|---|---|---|---|---|---|---|---|")
    for m, g in groups.items():
        print(
            f"| {m} | {g[0]['radius']:.4f} | {len(g)} | {fmt([r['particles'] for r in g], 0)}"
            f" | {fmt([r['bonds'] for r in g], 0)} | {fmt([r['peak'] for r in g], 2)}"
            f" | {fmt([r['E'] for r in g], 2)} | {fmt([r['nu'] for r in g], 3)} |"
        )
    for key, title, digits in [
        ("n", "cracks at the end of each stage", 0),
        ("d", "cracks per 1,000 bonds at the end of each stage", 2),
        ("l", "crack length per area (mm/mm^2) at the end of each stage", 4),
    ]:
        print(f"\n{title}:\n")
        print("| mode | " + " | ".join(STAGES) + " |")
        print("|---|" + "---|" * len(STAGES))
        for m, g in groups.items():
            cells = [fmt([r[f"{key}{s}"] for r in g], digits) for s in STAGES]
            print(f"| {m} | " + " | ".join(cells) + " |")
    base = modes[0]
    by_seed = {r["seed"]: r for r in groups[base]}
    print(f"\nSeed by seed against {base} (100 (x / x_{base} - 1)):\n")
    cols = ["peak", "E"] + [f"d{s}" for s in STAGES]
    names = ["peak", "E"] + [f"per-bond cracks {s}" for s in STAGES]
    print("| mode | seeds | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(cols))
    for m in modes[1:]:
        pairs = [(r, by_seed[r["seed"]]) for r in groups[m] if r["seed"] in by_seed]
        cells = []
        for c in cols:
            v = [100.0 * (r[c] / b[c] - 1.0) for r, b in pairs if b[c] != 0.0]
            cells.append(fmt(v, 1) if v else "-")
        print(f"| {m} | {len(pairs)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
