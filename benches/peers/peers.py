#!/usr/bin/env python3
"""Side-by-side time per step of itzdem and LAMMPS on the same bonded 2D disk specimen.

The specimen is itzdem's own (`itzdem specimen`): LAMMPS reads its positions, radii and bonds,
so both codes integrate the same disks and the same bond network. The two codes take turns
(itzdem, LAMMPS, itzdem, LAMMPS, ...) so that the host's drift hits both alike. See README.md
in this folder for what the LAMMPS model is and is not.

Run from the repository root (python >= 3.11, standard library only; LAMMPS itself runs from
the venv, see requirements.txt):

    python3 benches/peers/peers.py --pairs 3                 # full scale (~259k disks)
    python3 benches/peers/peers.py --particles 20000 --pairs 1 --steps 100   # quick
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import platform
import re
import shutil
import statistics
import struct
import subprocess
import sys
import time
import tomllib
from array import array
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
TEMPLATE = HERE / "in.peers.lmp"
REQUIREMENTS = HERE / "requirements.txt"

# itzdem's bench scales radii and bond gap by one factor for `--particles N`
# (src/engine/bench.rs, scale_pipeline): n ~ area * 0.825 / ((1 - overlap)^2 pi r_mean^2).
PACKED_FRACTION = 0.825
# The adaptive loading rate must be off for a fixed-rate timing. New key first, then the old.
ADAPTIVE_KEYS = ["solver.adaptive_rate.enabled=false", "loading.adaptive.enabled=false"]
# ITZ presets (src/config/itz.rs): ratios on the mortar's moduli and strengths, layers 1..5.
ITZ_PRESETS = {
    "table2": [0.80, 0.86, 0.90, 0.94, 0.98],
    "linear": [0.80 + 0.18 * k / 4.0 for k in range(5)],
    "u-shape": [0.98, 0.86, 0.80, 0.86, 0.98],
    "uniform": [0.896] * 5,
}
# Viscous damping of the LAMMPS bonds and contacts, as a fraction of critical (LAMMPS has no
# local, non-viscous damping like itzdem's and PFC's; the cost per step does not depend on it).
DAMPING_RATIO = 0.05

LAMMPS_PROBE = r"""
import json, os, sys
from lammps import lammps
l = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
pk = list(l.installed_packages)
out = {
    "version": l.version(),
    "packages": pk,
    "has_mpi_support": bool(l.has_mpi_support),
    "has_mpi4py": bool(l.has_mpi4py),
    "GRANULAR": l.has_package("GRANULAR"),
    "BPM": l.has_package("BPM"),
    "OPENMP": l.has_package("OPENMP"),
    "accelerators": l.accelerator_config,
    "omp_pair_styles": [s for s in l.available_styles("pair") if s.endswith("/omp") and "gran" in s],
    "lmp": os.path.join(os.path.dirname(sys.modules["lammps"].__file__), "lmp"),
}
l.close()
print("PROBE " + json.dumps(out))
"""


def die(msg: str) -> None:
    print(f"peers: error: {msg}", file=sys.stderr)
    sys.exit(2)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- host


def cpu_info() -> dict:
    model, flags = platform.processor() or "unknown", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, val = line.partition(":")
            key = key.strip()
            if key == "model name" and model in ("unknown", "", "x86_64"):
                model = val.strip()
            elif key == "flags" and not flags:
                flags = set(val.split())
    except OSError:
        pass
    return {
        "cpu_model": model,
        "avx512": "avx512f" in flags,
        "avx2": "avx2" in flags,
        "cores": os.cpu_count(),
    }


# ---------------------------------------------------------------- LAMMPS install


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def ensure_venv(venv: Path, create: bool) -> None:
    if venv_python(venv).exists():
        return
    if not create:
        die(
            f"no venv at {venv}. Create it with:\n"
            f"  python3 -m venv {venv} && {venv}/bin/pip install -r {REQUIREMENTS}\n"
            "or pass --create-venv"
        )
    log(f"creating {venv} and installing {REQUIREMENTS.name} ...")
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run(
        [str(venv_python(venv)), "-m", "pip", "install", "-q", "-r", str(REQUIREMENTS)],
        check=True,
    )


def lammps_env(venv: Path, threads: int) -> dict:
    """The environment LAMMPS runs in: the mpich wheel's libmpi.so.12 on the loader path."""
    env = dict(os.environ)
    libdirs = sorted({str(Path(p).parent) for p in glob.glob(str(venv / "**" / "libmpi.so*"), recursive=True)})
    if libdirs:
        env["LD_LIBRARY_PATH"] = ":".join(libdirs + [env.get("LD_LIBRARY_PATH", "")]).rstrip(":")
    env["OMP_NUM_THREADS"] = str(threads)
    return env


def probe_lammps(venv: Path) -> dict:
    env = lammps_env(venv, 1)
    r = subprocess.run(
        [str(venv_python(venv)), "-c", LAMMPS_PROBE], env=env, capture_output=True, text=True
    )
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("PROBE ")), None)
    if r.returncode != 0 or line is None:
        die(
            "the LAMMPS Python package does not run here:\n"
            + (r.stderr.strip().splitlines() or ["(no message)"])[-1]
            + f"\n(is {REQUIREMENTS} installed into {venv}, with the mpich wheel?)"
        )
    info = json.loads(line[len("PROBE ") :])
    missing = [p for p in ("GRANULAR", "BPM") if not info[p]]
    if missing:
        die(
            f"this LAMMPS build lacks the package(s) {', '.join(missing)} "
            f"(installed: {', '.join(info['packages'])}); the benchmark needs GRANULAR "
            "(pair_style granular) and BPM (atom_style bpm/sphere, bond_style bpm/rotational)"
        )
    mpiexec = venv / "bin" / "mpiexec"
    info["mpiexec"] = str(mpiexec) if mpiexec.exists() else shutil.which("mpiexec")
    # The version line of the binary, e.g. "22 Jul 2025 - Update 4".
    h = subprocess.run([info["lmp"], "-h"], env=env, capture_output=True, text=True)
    m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)", h.stdout)
    info["version_string"] = m.group(1).strip() if m else str(info["version"])
    m = re.search(r"MPICH Version:\s+(\S+)", h.stdout)
    info["mpi_library"] = f"MPICH {m.group(1)}" if m else "?"
    return info


# ---------------------------------------------------------------- pipeline and specimen


def load_pipeline(path: Path) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


def pick(p: dict, *paths: str, default=None):
    """The first of the dotted keys present in the pipeline (new names before old ones)."""
    for dotted in paths:
        cur = p
        for part in dotted.split("."):
            if not isinstance(cur, dict) or part not in cur:
                break
            cur = cur[part]
        else:
            return cur
    return default


def scaled_particle_sets(p: dict, n: int | None) -> list[str]:
    """`--set` overrides that give itzdem's `bench --particles n` specimen."""
    if n is None:
        return []
    pt = p["particles"]
    area = p["specimen"]["width_mm"] * p["specimen"]["height_mm"]
    r_mean = 0.5 * (pt["radius_min_mm"] + pt["radius_max_mm"])
    fraction = PACKED_FRACTION / (1.0 - pt.get("overlap", 0.0)) ** 2
    s = math.sqrt(area * fraction / (math.pi * max(n, 1))) / r_mean
    return [
        f"particles.radius_min_mm={pt['radius_min_mm'] * s!r}",
        f"particles.radius_max_mm={pt['radius_max_mm'] * s!r}",
        f"particles.bond_gap_mm={pt['bond_gap_mm'] * s!r}",
    ]


def read_varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = result = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, i
        shift += 7


def packed_varints(buf: bytes) -> list[int]:
    out, i, n = [], 0, len(buf)
    append = out.append
    while i < n:
        b = buf[i]
        if b < 0x80:
            append(b)
            i += 1
        else:
            v, i = read_varint(buf, i)
            append(v)
    return out


def decode_specimen(raw: bytes) -> dict:
    """The fields of itzdem.Specimen (schemas/itzdem/specimen.proto) that LAMMPS needs."""
    doubles = {4: "width", 5: "height"}
    packed_d = {10: "x", 11: "y", 12: "radius"}
    packed_v = {13: "phase", 20: "bond_i", 21: "bond_j", 22: "bond_class"}
    out: dict = {}
    i, n = 0, len(raw)
    while i < n:
        key, i = read_varint(raw, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            _, i = read_varint(raw, i)
        elif wire == 1:
            if field in doubles:
                out[doubles[field]] = struct.unpack_from("<d", raw, i)[0]
            i += 8
        elif wire == 5:
            i += 4
        elif wire == 2:
            ln, i = read_varint(raw, i)
            chunk = raw[i : i + ln]
            i += ln
            if field in packed_d:
                a = array("d")
                a.frombytes(chunk)
                if sys.byteorder != "little":
                    a.byteswap()
                out[packed_d[field]] = a
            elif field in packed_v:
                out[packed_v[field]] = packed_varints(chunk)
        else:
            raise ValueError(f"specimen: unexpected wire type {wire}")
    for k in ("x", "y", "radius", "bond_i", "bond_j", "bond_class"):
        if k not in out:
            raise ValueError(f"specimen: field {k} missing")
    out.setdefault("phase", [0] * len(out["x"]))
    return out


def zstd_decompress(path: Path) -> bytes:
    try:
        import zstandard  # type: ignore

        with open(path, "rb") as f:
            return zstandard.ZstdDecompressor().stream_reader(f).read()
    except ImportError:
        pass
    exe = shutil.which("zstd")
    if exe is None:
        die("reading the specimen needs the `zstd` command or the `zstandard` module")
    return subprocess.run([exe, "-dc", str(path)], check=True, capture_output=True).stdout


def build_specimen(args, p: dict, work: Path) -> Path:
    sets = scaled_particle_sets(p, args.particles)
    out = work / f"specimen-{args.particles or 'full'}"
    if not (out / "specimen.pb.zst").exists():
        cmd = [str(args.itzdem), "specimen", str(args.pipeline), "--out", str(out)]
        for s in sets:
            cmd += ["--set", s]
        log("building the specimen: " + " ".join(cmd))
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out / "specimen.pb.zst"


# ---------------------------------------------------------------- the LAMMPS model


def bond_classes(p: dict) -> list[dict]:
    """Moduli and strengths of itzdem's seven bond classes: 0 aggregate, 1..5 ITZ, 6 mortar."""
    agg, mor = p["materials"]["aggregate"], p["materials"]["mortar"]
    preset = pick(p, "itz.preset", default="table2")
    factors = pick(p, "itz.factors", default=None) or ITZ_PRESETS.get(preset, ITZ_PRESETS["table2"])

    def cls(m: dict, f: float) -> dict:
        return {
            "E": m["bond_modulus_gpa"] * 1e9 * f,
            "kappa": m.get("stiffness_ratio", 1.5),
            "sigma": m["tensile_strength_mpa"] * 1e6 * f,
            "coh": m["cohesion_mpa"] * 1e6 * f,
            "lam": m.get("radius_multiplier", 1.0),
            "mu": m.get("friction", 0.3),
            "rho": m["density_kg_m3"],
        }

    return [cls(agg, 1.0)] + [cls(mor, f) for f in factors] + [cls(mor, 1.0)]


def bond_law(c: dict, r_ref: float) -> dict:
    """LAMMPS bpm/rotational coefficients for one class, at the reference radius r_ref.

    itzdem's bonded contact is PFC's linear contact plus the parallel bond, acting together:
    normal k_n + kb_n A = E t + (E / 2R) 2R t = 2 E t for two equal disks (t = 1 m), shear
    that over kappa, bending kb_n I = E R^2 t / 3 (I = 2/3 R^3 t). One bpm/rotational bond with
    those sums carries the same stiffness; LAMMPS's bond stiffness is per type, not per pair
    of radii, so r_ref is the mean radius.
    """
    t = 1.0
    rb = c["lam"] * r_ref
    area, inertia = 2.0 * rb * t, 2.0 / 3.0 * rb**3 * t
    kn_contact = c["E"] * t
    kbn = c["E"] / (2.0 * r_ref)
    kr = kn_contact + kbn * area
    ks = kr / c["kappa"]
    kb = kbn * inertia
    mass = c["rho"] * math.pi * r_ref**2 * t
    m_eff, i_eff = 0.5 * mass, 0.25 * mass * r_ref**2
    z = DAMPING_RATIO
    return {
        "kr": kr,
        "ks": ks,
        "kt": kb,
        "kb": kb,
        "fcr": c["sigma"] * area,
        "fcs": c["coh"] * area,
        "tct": 1e30,  # no twist in 2D
        "tcb": c["sigma"] * inertia / rb,
        "gn": 2 * z * math.sqrt(m_eff * kr),
        "gs": 2 * z * math.sqrt(m_eff * ks),
        "gr": 2 * z * math.sqrt(i_eff * kb),
        "gt": 2 * z * math.sqrt(i_eff * kb),
    }


def pair_law(e: float, kappa: float, mu: float, rho: float, r_ref: float) -> str:
    """pair_style granular coefficients of an unbonded (or broken) contact: PFC's linear
    contact k_n = E t for equal disks as a Hooke spring, a linear history tangential spring
    k_n / kappa with Coulomb friction, and a rolling spring with damping (SDS)."""
    kn = e * 1.0
    kt = kn / kappa
    m_eff = 0.5 * rho * math.pi * r_ref**2
    eta = 2 * DAMPING_RATIO * math.sqrt(kn / m_eff)  # mass_velocity: F = -eta m_eff v_n
    return (
        f"hooke {kn:.6g} {eta:.6g} damping mass_velocity "
        f"tangential linear_history {kt:.6g} 1.0 {mu:g} "
        f"rolling sds {kt:.6g} 1.0 0.1"
    )


def write_lammps_inputs(spec: dict, p: dict, work: Path, tag: str) -> dict:
    """Data file, coefficient file and the stable time step of the LAMMPS model."""
    xs, ys, rs = spec["x"], spec["y"], spec["radius"]
    phase = spec["phase"]
    bi, bj, bc = spec["bond_i"], spec["bond_j"], spec["bond_class"]
    n, nb = len(xs), len(bi)
    classes = bond_classes(p)
    r_lo, r_hi = min(rs), max(rs)
    r_ref = 0.5 * (r_lo + r_hi)
    laws = [bond_law(c, r_ref) for c in classes]

    # Stable step, the rule itzdem uses (physics.md 3.3): per disk sqrt(m / K_t) and
    # sqrt(I / K_r) over its bonds, times the pipeline's timestep_safety; with itzdem's
    # selective mass scaling (on in paper-fast) every aggregate disk slower than the mortar's
    # step is made just heavy enough to reach it, so LAMMPS gets the same masses.
    rho = [classes[0]["rho"] if ph == 1 else classes[6]["rho"] for ph in phase]
    mass = [rho[k] * math.pi * rs[k] ** 2 for k in range(n)]
    kt_sum = [0.0] * n
    kr_sum = [0.0] * n
    for a, b, c in zip(bi, bj, bc):
        law = laws[c]
        k = law["kr"] + law["ks"]
        kt_sum[a] += k
        kt_sum[b] += k
        kr_sum[a] += law["ks"] * rs[a] ** 2 + law["kb"]
        kr_sum[b] += law["ks"] * rs[b] ** 2 + law["kb"]

    def step_of(k: int, m: float) -> float:
        if kt_sum[k] == 0.0:
            return math.inf
        return min(math.sqrt(m / kt_sum[k]), math.sqrt(0.5 * m * rs[k] ** 2 / kr_sum[k]))

    dt_b = [step_of(k, mass[k]) for k in range(n)]
    dt_mortar = min((dt_b[k] for k in range(n) if phase[k] != 1), default=math.inf)
    dt_all = min(dt_b)
    # solver.selective_mass_scaling = true, or the old loading.selective_mass_substeps = 1.
    selective = pick(p, "solver.selective_mass_scaling", default=None)
    if selective is None:
        selective = pick(p, "loading.selective_mass_substeps", default=0) == 1
    scaled = 0
    if selective and math.isfinite(dt_mortar):
        for k in range(n):
            if phase[k] == 1 and dt_b[k] < dt_mortar:
                mass[k] *= (dt_mortar / dt_b[k]) ** 2
                scaled += 1
        base = dt_mortar
    else:
        base = dt_all
    safety = pick(p, "solver.timestep_safety", "loading.timestep_safety", default=0.8)
    dt = safety * base

    x0, y0 = min(xs) - r_hi, min(ys) - r_hi
    x1, y1 = max(xs) + r_hi, max(ys) + r_hi
    pad = 4 * r_hi
    data = work / f"data.{tag}"
    with open(data, "w") as f:
        f.write(f"itzdem specimen for LAMMPS ({tag})\n\n{n} atoms\n{nb} bonds\n")
        f.write(f"2 atom types\n{len(laws)} bond types\n\n")
        f.write(f"{x0 - pad!r} {x1 + pad!r} xlo xhi\n{y0 - pad!r} {y1 + pad!r} ylo yhi\n")
        f.write(f"{-r_hi!r} {r_hi!r} zlo zhi\n\nAtoms # bpm/sphere\n\n")
        lines = []
        for k in range(n):
            # bpm/sphere: id molecule type diameter density x y z. read_data makes the mass
            # 4/3 pi r^3 density even in 2D, so the density here is the one that gives
            # itzdem's disk mass per 1 m thickness (the disc inertia 1/2 m r^2 comes from
            # fix nve/bpm/sphere disc).
            dens = mass[k] / (4.0 / 3.0 * math.pi * rs[k] ** 3)
            lines.append(
                f"{k + 1} 0 {2 if phase[k] == 1 else 1} {2 * rs[k]!r} {dens!r} {xs[k]!r} {ys[k]!r} 0\n"
            )
        f.writelines(lines)
        f.write("\nBonds\n\n")
        f.writelines(f"{m + 1} {bc[m] + 1} {bi[m] + 1} {bj[m] + 1}\n" for m in range(nb))

    coeffs = work / f"coeffs.{tag}"
    mor, agg = classes[6], classes[0]
    with open(coeffs, "w") as f:
        f.write("# written by benches/peers/peers.py from the pipeline's materials\n")
        f.write(f"pair_coeff 1 1 {pair_law(mor['E'], mor['kappa'], mor['mu'], mor['rho'], r_ref)}\n")
        f.write(f"pair_coeff 1 2 {pair_law(mor['E'], mor['kappa'], mor['mu'], mor['rho'], r_ref)}\n")
        f.write(f"pair_coeff 2 2 {pair_law(agg['E'], agg['kappa'], agg['mu'], agg['rho'], r_ref)}\n")
        for t, law in enumerate(laws, start=1):
            vals = " ".join(
                f"{law[k]:.6g}"
                for k in ("kr", "ks", "kt", "kb", "fcr", "fcs", "tct", "tcb", "gn", "gs", "gr", "gt")
            )
            f.write(f"bond_coeff {t} {vals}\n")

    vplaten = pick(p, "experiment.platen_velocity_m_s", "loading.platen_velocity_m_s", default=0.02)
    return {
        "data": str(data),
        "coeffs": str(coeffs),
        "particles": n,
        "bonds": nb,
        "dt": dt,
        "dt_physical_masses": safety * dt_all,
        "mass_scaled_disks": scaled,
        "skin": 0.1 * r_hi,
        # Ghost cutoff past the longest bond (2 r_max + the bond gap) plus the skin.
        "commcut": 2.5 * r_hi + 0.1 * r_hi,
        "ybot": y0 + r_hi + 2 * r_hi,
        "ytop": y1 - r_hi - 2 * r_hi,
        "vplaten": vplaten,
    }


# ---------------------------------------------------------------- runs


def run_itzdem(args, extra_sets: list[str]) -> dict:
    base = [str(args.itzdem), "bench", "--pipeline", str(args.pipeline), "--steps", str(args.steps), "--json"]
    if args.particles:
        base += ["--particles", str(args.particles)]
    if args.itzdem_kernel:
        base += ["--kernel", args.itzdem_kernel]
    keys = [args.adaptive_key] if args.adaptive_key else ADAPTIVE_KEYS
    last = ""
    for key in keys:
        cmd = base + ["--set", key]
        for s in extra_sets:
            cmd += ["--set", s]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode == 0 and r.stdout.strip():
            out = json.loads(r.stdout.strip().splitlines()[-1])
            args.adaptive_key = key  # the accepted name, for the next pairs
            out["adaptive_key"] = key
            return out
        last = (r.stderr or r.stdout).strip()
    die(f"itzdem bench failed with every adaptive-rate key {keys}:\n{last}")
    return {}


LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def lammps_command(args, info: dict, model: dict, logfile: Path) -> tuple[list[str], dict]:
    mode = args.lammps_mode
    var = {
        "data": model["data"],
        "coeffs": model["coeffs"],
        "dt": repr(model["dt"]),
        "skin": repr(model["skin"]),
        "commcut": repr(model["commcut"]),
        "ybot": repr(model["ybot"]),
        "ytop": repr(model["ytop"]),
        "vplaten": repr(model["vplaten"]),
        "warmup": str(args.lammps_warmup),
        "steps": str(args.steps),
    }
    lmp = [info["lmp"], "-in", str(TEMPLATE), "-log", str(logfile), "-screen", "none", "-nocite"]
    for k, v in var.items():
        lmp += ["-var", k, v]
    if mode == "mpi":
        return [info["mpiexec"], "-n", str(args.cores)] + lmp, lammps_env(args.venv, 1)
    return lmp, lammps_env(args.venv, 1)  # serial


def run_lammps(args, info: dict, model: dict, idx: int) -> dict:
    logfile = args.work / f"log.lammps.{idx}"
    cmd, env = lammps_command(args, info, model, logfile)
    t0 = time.monotonic()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    text = logfile.read_text() if logfile.exists() else ""
    if r.returncode != 0:
        tail = "\n".join((text or r.stdout + r.stderr).strip().splitlines()[-15:])
        die(f"LAMMPS failed ({' '.join(cmd[:4])} ...), log {logfile}:\n{tail}")
    loops = LOOP_RE.findall(text)
    if len(loops) < 2:
        die(f"no timed 'Loop time' in {logfile}")
    sec, procs, steps, atoms = loops[1]
    # LAMMPS's own "% CPU use" of the timed run: below 100 the cores were shared.
    cpu = re.findall(r"^([0-9.]+)% CPU use", text, re.M)
    # Thermo rows "step ke bonds [touches]" after each run's header.
    rows = re.findall(r"^\s*(\d+)\s+([-0-9.eE+]+)\s+([-0-9.eE+]+)(?:\s+([-0-9.eE+]+))?\s*$", text, re.M)
    ke_start = float(rows[1][1]) if len(rows) > 1 else float("nan")
    last = rows[-1] if rows else None
    ms = float(sec) / int(steps) * 1e3
    return {
        "ms_per_step": ms,
        "particles": int(atoms),
        "procs": int(procs),
        "steps": int(steps),
        # nbond/atom counts each bond at both of its disks.
        "bonds_end": int(float(last[2]) / 2) if last else None,
        "touching_pairs_end": int(float(last[3]) / 2) if last and last[3] else None,
        "kinetic_energy_end_j": float(last[1]) if last else None,
        "kinetic_energy_after_warmup_j": ke_start,
        "cpu_use_percent": float(cpu[1]) if len(cpu) > 1 else None,
        "process_wall_s": wall,
        "log": str(logfile),
    }


# ---------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=3, help="itzdem/LAMMPS pairs, alternated (default 3)")
    ap.add_argument("--particles", type=int, default=None, help="about this many disks (default: the pipeline's own, ~259k)")
    ap.add_argument("--steps", type=int, default=400, help="timed steps per run, both codes (default 400)")
    ap.add_argument("--lammps-warmup", type=int, default=50, help="untimed LAMMPS steps before the timed ones (itzdem's bench warms up 20)")
    ap.add_argument("--pipeline", type=Path, default=ROOT / "pipelines" / "paper-fast.toml")
    ap.add_argument("--itzdem-kernel", default=None,
                    help="itzdem's --kernel (default auto; e.g. lanes-avx2 for the AVX2 figure on an AVX-512 CPU)")
    ap.add_argument("--itzdem", type=Path, default=ROOT / "target" / "release" / "itzdem")
    ap.add_argument("--venv", type=Path, default=ROOT / "target" / "peers-venv")
    ap.add_argument("--create-venv", action="store_true", help="create the venv and install requirements.txt if it is missing")
    ap.add_argument("--work", type=Path, default=ROOT / "target" / "peers", help="specimen, LAMMPS data and logs")
    ap.add_argument("--lammps-mode", choices=["auto", "mpi", "serial"], default="auto",
                    help="auto: MPI ranks on all cores where the build has MPI, else serial. No "
                    "OpenMP mode: none of the styles used has an /omp variant (only the neighbor "
                    "build threads), and with -sf omp the same input blows up here (README)")
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--adaptive-key", default=None, help="override the --set that turns itzdem's adaptive rate off")
    ap.add_argument("--json", action="store_true", help="print one JSON object (the table goes to stderr)")
    args = ap.parse_args()
    args.pipeline = args.pipeline.resolve()
    args.work.mkdir(parents=True, exist_ok=True)
    args.work = args.work.resolve()
    if not args.itzdem.exists():
        die(f"{args.itzdem} missing: run `cargo build --release` first")

    host = cpu_info()
    ensure_venv(args.venv, args.create_venv)
    info = probe_lammps(args.venv)
    if args.lammps_mode == "auto":
        args.lammps_mode = "mpi" if info["has_mpi_support"] and info["mpiexec"] else "serial"
    if args.lammps_mode == "mpi" and not info["mpiexec"]:
        die("--lammps-mode mpi: no mpiexec in the venv or on PATH")
    parallel = {
        "mpi": f"MPI, {args.cores} ranks x 1 thread ({info['mpi_library']})",
        "serial": "serial, 1 rank x 1 thread (this build has no MPI)" if not info["has_mpi_support"]
        else "serial, 1 rank x 1 thread",
    }[args.lammps_mode]
    log(f"LAMMPS {info['version_string']} (version {info['version']}): GRANULAR yes, BPM yes, "
        f"MPI {'yes' if info['has_mpi_support'] else 'no'}, OPENMP {'yes' if info['OPENMP'] else 'no'}; running {parallel}")

    p = load_pipeline(args.pipeline)
    spec_file = build_specimen(args, p, args.work)
    log(f"reading {spec_file} ...")
    spec = decode_specimen(zstd_decompress(spec_file))
    model = write_lammps_inputs(spec, p, args.work, str(args.particles or "full"))
    log(f"LAMMPS model: {model['particles']} disks, {model['bonds']} bonds, dt {model['dt']:.4g} s "
        f"({model['mass_scaled_disks']} aggregate disks mass-scaled; {model['dt_physical_masses']:.4g} s without)")

    pairs = []
    for k in range(args.pairs):
        log(f"pair {k + 1}/{args.pairs}: itzdem ...")
        it = run_itzdem(args, [])
        log(f"  itzdem {it['ms_per_step']:.2f} ms/step ({it['particles']} particles, kernel {it['kernel']}); LAMMPS ...")
        lm = run_lammps(args, info, model, k + 1)
        ratio = (lm["ms_per_step"] / lm["particles"]) / (it["ms_per_step"] / it["particles"])
        # The same ratio in CPU time (all threads / ranks) per step, which a busy host
        # disturbs less than wall time: itzdem's cpu_ms_per_step, LAMMPS's loop time times
        # its "% CPU use" times the ranks.
        lm["cpu_ms_per_step"] = (
            lm["ms_per_step"] * lm["cpu_use_percent"] / 100.0 * lm["procs"]
            if lm["cpu_use_percent"] is not None
            else None
        )
        cpu_ratio = (
            (lm["cpu_ms_per_step"] / lm["particles"]) / (it["cpu_ms_per_step"] / it["particles"])
            if lm["cpu_ms_per_step"] and it.get("cpu_ms_per_step")
            else None
        )
        log(f"  LAMMPS {lm['ms_per_step']:.2f} ms/step ({lm['particles']} particles); ratio {ratio:.2f}")
        pairs.append(
            {"itzdem": it, "lammps": lm, "ratio_per_particle_step": ratio, "cpu_ratio_per_particle_step": cpu_ratio}
        )

    med = statistics.median
    it_ms = med(q["itzdem"]["ms_per_step"] for q in pairs)
    lm_ms = med(q["lammps"]["ms_per_step"] for q in pairs)
    it0, lm0 = pairs[0]["itzdem"], pairs[0]["lammps"]
    it_dt, lm_dt = it0["timestep_s"], model["dt"]
    summary = {
        "host": host,
        "lammps": {
            "version": info["version"],
            "version_string": info["version_string"],
            "parallel": parallel,
            "mode": args.lammps_mode,
            "has_mpi_support": info["has_mpi_support"],
            "openmp_package": info["OPENMP"],
            "granular_omp_styles": info["omp_pair_styles"],
        },
        "itzdem": {"kernel": it0["kernel"], "threads": it0.get("threads"), "adaptive_key": it0["adaptive_key"]},
        "command": " ".join([Path(sys.executable).name] + sys.argv),
        "steps": args.steps,
        "pairs": pairs,
        "median": {
            "itzdem_ms_per_step": it_ms,
            "lammps_ms_per_step": lm_ms,
            "itzdem_particles": it0["particles"],
            "lammps_particles": lm0["particles"],
            "itzdem_contacts": it0["contacts"],
            "lammps_bonds": model["bonds"],
            "lammps_touching_pairs": lm0["touching_pairs_end"],
            "ratio_per_particle_step": med(q["ratio_per_particle_step"] for q in pairs),
            "cpu_ratio_per_particle_step": med(
                [q["cpu_ratio_per_particle_step"] for q in pairs if q["cpu_ratio_per_particle_step"]] or [float("nan")]
            ),
            "itzdem_timestep_s": it_dt,
            "lammps_timestep_s": lm_dt,
            "itzdem_wall_s_per_simulated_s": it_ms * 1e-3 / it_dt,
            "lammps_wall_s_per_simulated_s": lm_ms * 1e-3 / lm_dt,
        },
        "lammps_model": model,
    }
    print_table(summary, sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(summary, indent=2))


def print_table(s: dict, f) -> None:
    h, m = s["host"], s["median"]
    w = lambda *a: print(*a, file=f)  # noqa: E731
    w(f"CPU: {h['cpu_model']} ({h['cores']} cores), AVX-512: {'yes' if h['avx512'] else 'no'}, AVX2: {'yes' if h['avx2'] else 'no'}")
    w(f"LAMMPS {s['lammps']['version_string']}: {s['lammps']['parallel']}")
    w(f"itzdem kernel: {s['itzdem']['kernel']}, {s['itzdem']['threads']} threads; adaptive rate off by --set {s['itzdem']['adaptive_key']}")
    w(f"{s['steps']} timed steps per run")
    w("")
    w(f"{'pair':>4} {'itzdem ms/step':>15} {'LAMMPS ms/step':>15} {'ratio/particle-step':>20} {'CPU-time ratio':>15}")
    for k, q in enumerate(s["pairs"], start=1):
        cr = q["cpu_ratio_per_particle_step"]
        w(f"{k:>4} {q['itzdem']['ms_per_step']:>15.2f} {q['lammps']['ms_per_step']:>15.2f} "
          f"{q['ratio_per_particle_step']:>20.2f} {cr if cr is not None else float('nan'):>15.2f}")
    w(f"{'med':>4} {m['itzdem_ms_per_step']:>15.2f} {m['lammps_ms_per_step']:>15.2f} "
      f"{m['ratio_per_particle_step']:>20.2f} {m['cpu_ratio_per_particle_step']:>15.2f}")
    w("")
    w(f"particles: itzdem {m['itzdem_particles']} ({m['itzdem_contacts']} contacts), LAMMPS {m['lammps_particles']} "
      f"({m['lammps_bonds']} bonds, {m['lammps_touching_pairs']} touching pairs)")
    w(f"time step: itzdem {m['itzdem_timestep_s']:.4g} s, LAMMPS {m['lammps_timestep_s']:.4g} s")
    w(f"wall time per simulated second: itzdem {m['itzdem_wall_s_per_simulated_s']:.4g} s, "
      f"LAMMPS {m['lammps_wall_s_per_simulated_s']:.4g} s")
    w("ratio = (LAMMPS ms/step / LAMMPS particles) / (itzdem ms/step / itzdem particles); > 1: LAMMPS slower")
    w("CPU-time ratio: the same with CPU time per step of all threads/ranks (less disturbed by a busy host)")


if __name__ == "__main__":
    main()
