#!/usr/bin/env python3
"""Candidates for early cracking, each paired seed by seed with a base mode.

    python3 pipelines/studies/early_candidates.py runs/ecc [--base base] [--strain]
    python3 pipelines/studies/early_candidates.py runs/ecc --with runs/ecc-genesis
    python3 pipelines/studies/early_candidates.py runs/ecc-half-v --against runs/ecc

Reads every run folder of a sweep (its runs.json and each run's report.json) and prints two
Markdown tables. The first has one row per mode: the mean over its seeds of the peak, E, the
cumulative cracks at the ends of stages I-IV (fractions of the peak stress, as the paper), the
ITZ share, the centre share and the platen-band share of the cracks of stages I-II, and the
stress fraction at the first crack. The second has, for each mode against the base, the mean
and standard error of the paired differences over the seeds both have (cracks as differences of
counts, the rest as differences of values).

With --with OTHER (repeatable), the modes of another sweep join the first's (e.g. a candidate
run as its own sweep, paired with this one's base).

With --against OTHER, the second table pairs each mode and seed with the same mode and seed of
another sweep instead (e.g. the same candidates at half the platen velocity).

With --strain, the itzdem Python package (pip install ./python) reads each run's log and adds,
beside the table (never for the targets), the cracks at 50 % and 80 % of the peak strain and
at the peak strain: stage ends defined by strain instead of stress.
"""
import json
import math
import pathlib
import statistics
import sys

STAGES = ["I", "II", "III", "IV"]
COLS = [
    ("peak_mpa", "peak (MPa)", 2),
    ("e_gpa", "E (GPa)", 2),
    ("c_I", "cracks I", 1),
    ("c_II", "cracks II", 1),
    ("c_III", "cracks III", 1),
    ("c_IV", "cracks IV", 1),
    ("itz_I_II", "ITZ share I-II (%)", 1),
    ("centre_I_II", "centre share I-II (%)", 1),
    ("platen_I_II", "platen-band share I-II (%)", 1),
    ("first_crack", "first crack / peak", 3),
]
STRAIN_COLS = [
    ("s_50", "cracks at 0.5 peak strain", 1),
    ("s_80", "cracks at 0.8 peak strain", 1),
    ("s_100", "cracks at peak strain", 1),
]


def measure(run: pathlib.Path, with_strain: bool) -> dict:
    r = json.load(open(run / "report.json"))
    by = {s["name"]: s for s in r["stages"]}
    m = {"peak_mpa": r["peak_stress_mpa"], "e_gpa": r["youngs_modulus_gpa"]}
    for s in STAGES:
        m[f"c_{s}"] = by[s]["cracks"]["total"] if s in by and by[s]["complete"] else None
    new = [by[s] for s in ("I", "II") if s in by]
    n = sum(s["new_cracks"]["total"] for s in new)
    if n:
        itz = sum(s["new_cracks"][f"itz{k}"] for k in range(1, 6) for s in new)
        m["itz_I_II"] = 100.0 * itz / n
        m["centre_I_II"] = 100.0 * sum(s["new_by_zone"]["centre"] for s in new) / n
        m["platen_I_II"] = 100.0 * sum(s["new_by_zone"]["near_platens"] for s in new) / n
    th = r.get("thresholds") or {}
    fc = th.get("first_crack") if isinstance(th, dict) else None
    if isinstance(fc, dict) and fc.get("stress_mpa") is not None:
        m["first_crack"] = fc["stress_mpa"] / r["peak_stress_mpa"]
    if with_strain:
        m.update(strain_stages(run, r["peak_strain"]))
    return m


def strain_stages(run: pathlib.Path, peak_strain: float) -> dict:
    import itzdem  # only with --strain

    strain = itzdem.open(run).cracks["strain"].to_numpy()
    return {
        f"s_{int(round(100 * f))}": int((strain <= f * peak_strain).sum()) for f in (0.5, 0.8, 1.0)
    }


def runs_of(sweep: pathlib.Path):
    listed = json.load(open(sweep / "runs.json"))
    items = listed["runs"] if isinstance(listed, dict) else listed
    for item in items:
        d = sweep / item["id"]
        if (d / "report.json").is_file():
            yield item, d


def mode_of(item) -> str:
    return str(item["values"]["mode"])


def fmt(x, digits):
    return "-" if x is None else f"{x:,.{digits}f}"


def main(argv):
    if not argv or argv[0].startswith("-"):
        sys.exit(__doc__)
    sweep = pathlib.Path(argv[0])
    base = argv[argv.index("--base") + 1] if "--base" in argv else "base"
    with_strain = "--strain" in argv
    cols = COLS + (STRAIN_COLS if with_strain else [])
    data = load(sweep, with_strain)
    for k, a in enumerate(argv):
        if a == "--with":
            data.update(load(pathlib.Path(argv[k + 1]), with_strain))
    if "--against" in argv:
        other = pathlib.Path(argv[argv.index("--against") + 1])
        table(data, cols)
        print()
        print(f"Paired differences against the same mode and seed of `{other}`:")
        print()
        paired(data, load(other, with_strain), cols, None)
        return
    if base not in data:
        sys.exit(f"{sweep}: no finished run of mode {base!r}")
    table(data, cols)
    print()
    print(f"Paired differences against `{base}` (mean +- standard error over the shared seeds):")
    print()
    paired(data, {m: data[base] for m in data}, cols, base)


def load(sweep: pathlib.Path, with_strain: bool) -> dict:
    data = {}
    for item, d in runs_of(sweep):
        data.setdefault(mode_of(item), {})[int(item["values"]["seed"])] = measure(d, with_strain)
    return data


def table(data: dict, cols: list) -> None:
    print("| mode | seeds | " + " | ".join(c[1] for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for mode, runs in data.items():
        cells = []
        for key, _title, digits in cols:
            v = [m[key] for m in runs.values() if m.get(key) is not None]
            cells.append(fmt(statistics.fmean(v), digits) if v else "-")
        print(f"| {mode} | {len(runs)} | " + " | ".join(cells) + " |")


def paired(data: dict, against: dict, cols: list, skip) -> None:
    """Mean and standard error of data[mode][seed] - against[mode][seed] per column."""
    print("| mode | seeds | " + " | ".join(c[1] for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for mode, runs in data.items():
        if mode == skip or mode not in against:
            continue
        ref = against[mode]
        seeds = sorted(set(runs) & set(ref))
        cells = []
        for key, _title, digits in cols:
            d = [
                runs[s][key] - ref[s][key]
                for s in seeds
                if runs[s].get(key) is not None and ref[s].get(key) is not None
            ]
            if not d:
                cells.append("-")
            elif len(d) == 1:
                cells.append(f"{d[0]:+,.{digits}f}")
            else:
                se = statistics.stdev(d) / math.sqrt(len(d))
                cells.append(f"{statistics.fmean(d):+,.{digits}f} +- {se:,.{digits}f}")
        print(f"| {mode} | {len(seeds)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
