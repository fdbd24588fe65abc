"""Read times of the itzdem package on one run: `/stress` + `/cracks` into DataFrames, the
specimen tables, and single particle and bond frames, each in a fresh process (so nothing is
cached between repeats), repeated; prints best and median, and the peak memory (maxrss).

    python python/bench_read.py RUN_FOLDER_OR_MCAP [--repeat 5]
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys

ONE = r"""
import json, resource, sys, time
import itzdem
path, what = sys.argv[1], sys.argv[2]
t0 = time.perf_counter()
run = itzdem.open(path)
t_open = time.perf_counter() - t0
out = {"open_s": t_open}
t = time.perf_counter()
if what == "tables":
    s, c = run.stress, run.cracks
    out["rows"] = [len(s), len(c)]
elif what == "specimen":
    p, b, a = run.particles, run.bonds, run.aggregates
    out["rows"] = [len(p), len(b), len(a)]
elif what.startswith("particles:"):
    n = run.particle_frame_count
    k = int(what.split(":")[1]) % n
    f = run.particle_frame(k)
    out["rows"] = [len(f["ux_m"]), n]
elif what.startswith("particles-step:"):
    # The step of frame k, known to the caller beforehand (as from an earlier listing).
    f = run.particle_frame(step=int(what.split(":")[1]))
    out["rows"] = [len(f["ux_m"]), f["step"]]
elif what.startswith("bonds:"):
    n = run.bond_frame_count
    k = int(what.split(":")[1]) % n
    f = run.bond_frame(k)
    out["rows"] = [len(f["state"]), n]
out["seconds"] = time.perf_counter() - t
out["total_s"] = time.perf_counter() - t0
out["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(out))
"""


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    log = a.path if a.path.endswith(".mcap") else os.path.join(a.path, "run.mcap")
    size = sum(
        os.path.getsize(os.path.join(os.path.dirname(log), n))
        for n in os.listdir(os.path.dirname(log) or ".")
        if n == "run.mcap" or (n.startswith("run.") and n.endswith(".mcap"))
    )
    print(f"log: {a.path} ({size / 1e6:.1f} MB in segments)")
    print(f"cpu: {cpu_model()}, {os.cpu_count()} logical CPUs; python {platform.python_version()}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at start: {load:.2f}")
    cases = [
        ("/stress + /cracks -> DataFrames", "tables"),
        ("specimen -> particles, bonds, aggregates", "specimen"),
        ("particle frame 0 (first)", "particles:0"),
        ("particle frame middle", "particles:15"),
        ("particle frame last", "particles:-1"),
        ("particle frame by step (middle)", "particles-step:MID"),
        ("bond frame last", "bonds:-1"),
    ]
    import itzdem

    steps = itzdem.open(a.path).particle_steps
    mid = int(steps[len(steps) // 2])
    worst_rss = 0.0
    for label, what in cases:
        what = what.replace("MID", str(mid))
        times, rows, rss = [], None, 0.0
        for _ in range(a.repeat):
            r = subprocess.run(
                [sys.executable, "-c", ONE, a.path, what],
                capture_output=True,
                text=True,
                check=True,
            )
            j = json.loads(r.stdout)
            times.append(j["seconds"])
            rows, rss = j["rows"], max(rss, j["maxrss_mb"])
        worst_rss = max(worst_rss, rss)
        print(
            f"{label:42s} best {min(times):7.3f} s  median {statistics.median(times):7.3f} s"
            f"  (n={a.repeat}, rows {rows}, maxrss {rss:.0f} MB)"
        )
    print(f"peak memory of any case: {worst_rss:.0f} MB (resource.getrusage maxrss)")


if __name__ == "__main__":
    main()
