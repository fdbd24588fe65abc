"""Stress-strain curve with the cumulative crack count, and a crack map, from an itzdem run.

    cargo run --release -- run pipelines/tiny.toml --out out/tiny
    python examples/python/stress_strain.py out/tiny          # writes out/tiny/py_*.png

Needs the package with its plotting extra: `pip install "./python[plot]"` (or matplotlib).
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

import itzdem  # noqa: E402


def stress_strain(run, out: Path) -> Path:
    s, c = run.stress, run.cracks
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(s["strain"] * 1e3, s["stress_pa"] / 1e6, color="k", lw=1.2, label="stress")
    ax.set_xlabel("axial strain (‰)")
    ax.set_ylabel("axial stress (MPa)")
    ax2 = ax.twinx()
    for mode, colour in (("tensile", "tab:blue"), ("shear", "tab:red")):
        sub = c[c["mode"] == mode]
        ax2.step(
            sub["strain"] * 1e3,
            np.arange(1, len(sub) + 1),
            where="post",
            color=colour,
            lw=1,
            label=f"{mode} cracks ({len(sub)})",
        )
    ax2.step(c["strain"] * 1e3, np.arange(1, len(c) + 1), where="post", color="0.5", lw=1,
             ls="--", label=f"all cracks ({len(c)})")
    ax2.set_ylabel("cumulative cracks")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper left", fontsize=8)
    peak = s["stress_pa"].idxmax()
    ax.set_title(
        f"{Path(run.folder).name}: peak {s['stress_pa'][peak] / 1e6:.2f} MPa "
        f"at strain {s['strain'][peak] * 1e3:.2f} ‰"
    )
    fig.tight_layout()
    path = out / "py_stress_strain.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def crack_map(run, out: Path) -> Path:
    """Cracks as short segments along the crack direction (the bond width long), coloured by
    mode, over the particles at the last frame (aggregate particles darker)."""
    p, c = run.particles, run.cracks
    frame = run.particle_frame(-1, positions=True)
    fig, ax = plt.subplots(figsize=(5, 9))
    agg = p["phase"].to_numpy() == 1
    r = p["radius_m"].to_numpy()
    for mask, colour in ((~agg, "0.85"), (agg, "0.6")):
        ax.scatter(frame["x_m"][mask] * 1e3, frame["y_m"][mask] * 1e3,
                   s=(r[mask] * 1e3) ** 2 * 6, color=colour, lw=0)
    for poly in run.aggregate_polygons:
        ax.fill(poly[:, 0] * 1e3, poly[:, 1] * 1e3, fill=False, ec="0.4", lw=0.5)
    # A crack runs along the tangent of the contact normal.
    t = c["normal_angle_rad"].to_numpy() + np.pi / 2
    h = c["width_m"].to_numpy() / 2
    x, y = c["x_m"].to_numpy(), c["y_m"].to_numpy()
    for mode, colour in (("tensile", "tab:blue"), ("shear", "tab:red")):
        m = (c["mode"] == mode).to_numpy()
        seg = np.stack(
            [
                np.column_stack([x[m] - h[m] * np.cos(t[m]), y[m] - h[m] * np.sin(t[m])]),
                np.column_stack([x[m] + h[m] * np.cos(t[m]), y[m] + h[m] * np.sin(t[m])]),
            ],
            axis=1,
        ) * 1e3
        ax.add_collection(LineCollection(seg, colors=colour, lw=1.5, label=f"{mode} ({m.sum()})"))
    w, hgt = run.size_m
    ax.set_xlim(0, w * 1e3)
    ax.set_ylim(0, hgt * 1e3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"cracks at step {frame['step']} (strain {frame['strain'] * 1e3:.2f} ‰)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = out / "py_crack_map.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main():
    if len(sys.argv) not in (2, 3):
        print("usage: stress_strain.py RUN_FOLDER [OUT_FOLDER]", file=sys.stderr)
        return 2
    run = itzdem.open(sys.argv[1])
    out = Path(sys.argv[2]) if len(sys.argv) == 3 else Path(run.folder)
    out.mkdir(parents=True, exist_ok=True)
    print(run)
    print(f"{len(run.stress)} stress samples, {len(run.cracks)} cracks, "
          f"{len(run.particles)} particles, {len(run.bonds)} bonds, "
          f"{len(run.particle_steps)} particle frames")
    for p in (stress_strain(run, out), crack_map(run, out)):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
