#!/usr/bin/env python3
"""Early cracking against the paper's milestones, one row per run.

    python3 pipelines/early_cracks.py [--mean] runs/scatter runs/itz-weak ...

Each argument is a run folder with report.json, or a sweep folder whose run folders have one.
With --mean, one row per group instead: runs whose folder names agree but for the leading
`seedN-` and the trailing hash, with the mean and sample standard deviation over them.
Prints a Markdown table: the run, peak stress and E, the cumulative cracks at the ends of
stages I (50 % of peak), II (80 %), III (the peak) and IV, the same per 1,000 mm^2 of
specimen next to the paper's (its counts over 150 x 300 mm: single digits, about 1,000,
about 3,000 and about 10,000), and the share of the cracks at the end of stage II that lie
in the ITZ (the paper: no mortar or aggregate cracks in stage II). Standard library only.
"""
import json
import pathlib
import re
import statistics
import sys

PAPER_AREA_MM2 = 150.0 * 300.0
PAPER = {"II": 1000.0, "III": 3000.0, "IV": 10000.0}
STAGES = ["I", "II", "III", "IV"]


def reports(paths):
    for arg in paths:
        p = pathlib.Path(arg)
        if (p / "report.json").is_file():
            yield p
        else:
            yield from sorted(d for d in p.iterdir() if (d / "report.json").is_file())


def measure(run):
    """(peak, E, cracks at the ends of I..IV, the same per 1,000 mm^2, ITZ share at II)."""
    r = json.load(open(run / "report.json"))
    e = r["specimen"]["extent"]
    area = (e["x1"] - e["x0"]) * (e["y1"] - e["y0"]) * 1e6
    by = {s["name"]: s for s in r["stages"]}
    total = [by[s]["cracks"]["total"] if s in by else None for s in STAGES]
    dens = [None if t is None else 1000.0 * t / area for t in total]
    c2 = by["II"]["cracks"] if "II" in by else None
    itz = None
    if c2 and c2["total"]:
        itz = 100.0 * sum(c2[f"itz{k}"] for k in range(1, 6)) / c2["total"]
    return [r["peak_stress_mpa"], r["youngs_modulus_gpa"]] + total + dens + [itz]


def fmt(values, digits, spread):
    v = [x for x in values if x is not None]
    if not v:
        return "-"
    m = statistics.mean(v)
    if spread and len(v) > 1:
        return f"{m:.{digits}f} +- {statistics.stdev(v):.{digits}f}"
    return f"{m:.{digits}f}"


def cells(rows, spread):
    col = lambda k: [r[k] for r in rows]
    n = len(STAGES)
    return [
        fmt(col(0), 2, spread),
        fmt(col(1), 2, spread),
        " / ".join(fmt(col(2 + k), 0, spread) for k in range(n)),
        " / ".join(fmt(col(2 + n + k), 1, spread) for k in range(n)),
        fmt(col(2 + 2 * n), 0, spread) + " %",
    ]


def group_name(run):
    name = re.sub(r"^seed\d+-", "", run.name)
    return re.sub(r"-[0-9a-f]{8}$", "", name)


def main(args):
    mean = "--mean" in args
    args = [a for a in args if a != "--mean"]
    if not args:
        sys.exit(__doc__)
    paper = " / ".join(
        ["<0.2"] + [f"{1000 * PAPER[s] / PAPER_AREA_MM2:.0f}" for s in STAGES[1:]]
    )
    first = "group (seeds)" if mean else "run"
    print(f"| {first} | peak (MPa) | E (GPa) | cracks at the end of I / II / III / IV "
          f"| per 1,000 mm^2 (paper {paper}) | ITZ share at the end of II |")
    print("|---|---|---|---|---|---|")
    runs = list(reports(args))
    if not mean:
        for run in runs:
            print("| " + " | ".join([run.name] + cells([measure(run)], False)) + " |")
        return
    groups = {}
    for run in runs:
        groups.setdefault(group_name(run), []).append(measure(run))
    for name, rows in groups.items():
        print("| " + " | ".join([f"{name} ({len(rows)})"] + cells(rows, True)) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
