"""Compares a full-scale paper-fast.toml run with an adaptive rate (a folder's run.log,
run.1.log, ...: the progress lines of its segments, every 400-600 steps; and its report.json)
with the full-scale run without it (data-samples/studies/full-scale-constant-rate/report.json), at the strains where that
run ended its stages (every stage end the run's progress lines reach). The folder is this
script's, or the one given.

    python3 data-samples/studies/full-scale-adaptive/compare.py > data-samples/studies/full-scale-adaptive/comparison.json
    python3 data-samples/studies/full-scale-adaptive/compare.py RUN_DIR > RUN_DIR/comparison.json

RUN_DIR holds run.log (and run.1.log, ... for resumed segments: the saved standard output of
`itzdem run`) and report.json; the reference is always data-samples/studies/full-scale-constant-rate/.

Step, strain and stress between two progress lines are interpolated linearly; crack counts
are those of the line before.
"""
import json
import re
import sys
from pathlib import Path

HERE = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else Path(__file__).resolve().parent
REF = Path(__file__).resolve().parent.parent / "full-scale-constant-rate" / "report.json"
LINE = re.compile(
    r"step (\d+) strain ([0-9.e+-]+) stress ([0-9.]+) MPa \(peak [0-9.]+\) cracks (\d+)"
)


def progress():
    rows = []
    text = (HERE / "run.log").read_text()
    k = 1
    while (HERE / f"run.{k}.log").exists():
        text += (HERE / f"run.{k}.log").read_text()
        k += 1
    for line in text.splitlines():
        m = LINE.match(line)
        if m:
            rows.append((int(m[1]), float(m[2]), float(m[3]), int(m[4])))
    return rows


def interpolate(rows, column, value):
    """(step, strain, stress, cracks) where `column` first reaches `value`."""
    for a, b in zip(rows, rows[1:]):
        if a[column] <= value <= b[column] and b[column] > a[column]:
            t = (value - a[column]) / (b[column] - a[column])
            # Crack counts are not interpolated: the count of the line before.
            return [a[k] + t * (b[k] - a[k]) for k in range(3)] + [a[3]]
    sys.exit(f"run.log: {value} not reached in column {column}")


def main():
    rows = progress()
    ref = json.loads(REF.read_text())
    peak = ref["peak_stress_mpa"]
    out = {"reference": "data-samples/studies/full-scale-constant-rate/report.json (adaptive rate off)", "stage_ends": []}
    for stage in ref["stages"]:
        # Past the peak the strain still grows, so a stage end the run got to is reached.
        if stage["end_strain"] > rows[-1][1]:
            continue
        step, strain, stress, cracks = interpolate(rows, 1, stage["end_strain"])
        out["stage_ends"].append(
            {
                "stage": stage["name"],
                "strain": stage["end_strain"],
                "reference_stress_mpa": stage["end_stress_mpa"],
                "adaptive_stress_mpa": stress,
                "stress_change_percent": 100 * (stress / stage["end_stress_mpa"] - 1),
                "reference_cracks": stage["cracks"]["total"],
                "adaptive_cracks": cracks,
                "reference_step": stage["end_step"],
                "adaptive_step": step,
                "step_change_percent": 100 * (step / stage["end_step"] - 1),
            }
        )
    # The reference run's secant modulus window: 30-50 % of its peak.
    lo = interpolate(rows, 2, 0.3 * peak)
    hi = interpolate(rows, 2, 0.5 * peak)
    e = (hi[2] - lo[2]) / (hi[1] - lo[1]) / 1e3
    out["youngs_modulus_gpa"] = {
        "window_mpa": [0.3 * peak, 0.5 * peak],
        "reference": ref["youngs_modulus_gpa"],
        "adaptive": e,
        "change_percent": 100 * (e / ref["youngs_modulus_gpa"] - 1),
    }
    # Each run's own analysis (report.json): peak, E and the stages it completed.
    own = json.loads((HERE / "report.json").read_text())
    out["reports"] = {
        "peak_stress_mpa": [ref["peak_stress_mpa"], own["peak_stress_mpa"]],
        "peak_reached": [ref["peak_reached"], own["peak_reached"]],
        "peak_step": [ref["peak_step"], own["peak_step"]],
        "youngs_modulus_gpa": [ref["youngs_modulus_gpa"], own["youngs_modulus_gpa"]],
        "stages": [
            {
                "stage": r["name"],
                "cracks": [r["cracks"]["total"], o["cracks"]["total"]],
                "end_step": [r["end_step"], o["end_step"]],
            }
            for r, o in zip(ref["stages"], own["stages"])
            if r["complete"] and o["complete"]
            # An interrupted run's stage V ends where it was stopped, not at 30 % of peak.
            and not (o["name"] == "V" and own["run"]["end_reason"] != "completed")
        ],
        "order": f"[without the rate (../full-scale-constant-rate), with it ({HERE.name})]",
    }
    first = next(r for r in rows if r[3] > 0)
    out["first_crack_by"] = {"step": first[0], "strain": first[1], "stress_mpa": first[2]}
    out["last_line"] = {"step": rows[-1][0], "strain": rows[-1][1], "stress_mpa": rows[-1][2],
                        "cracks": rows[-1][3]}
    json.dump(out, sys.stdout, indent=2)
    print()


main()
