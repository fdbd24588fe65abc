"""Tests of the itzdem package against a fresh run (tests/python_package.rs writes it).

Environment:
  ITZDEM_TEST_RUN      a run folder (`itzdem run pipelines/tiny.toml --out DIR`), with
                       `expected.json` from the Rust reader next to it when run from cargo
  ITZDEM_TEST_RESUMED  optional: the same pipeline interrupted and resumed (run.mcap +
                       run.1.mcap), same expected.json format
Without ITZDEM_TEST_RUN the committed sample data-samples/golden/tiny is used.
"""
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import itzdem

ROOT = Path(__file__).resolve().parents[2]
RUN = Path(os.environ.get("ITZDEM_TEST_RUN", ROOT / "data-samples/golden/tiny"))
RESUMED = os.environ.get("ITZDEM_TEST_RESUMED")


def expected(folder):
    p = Path(folder) / "expected.json"
    return json.loads(p.read_text()) if p.is_file() else None


@pytest.fixture(scope="module")
def run():
    return itzdem.open(RUN)


def test_columns_and_units(run):
    s, c = run.stress, run.cracks
    for col in ["step", "time_s", "strain", "stress_pa", "top_force_n", "bottom_force_n",
                "lateral_strain", "cracks_total", "cracks_tensile", "cracks_shear",
                "cracks_aggregate", "cracks_itz1", "cracks_itz5", "cracks_mortar",
                "kinetic_energy_j", "unbalanced_force_ratio", "platen_velocity_m_s"]:
        assert col in s.columns, col
    for col in ["step", "time_s", "strain", "stress_pa", "x_m", "y_m", "normal_angle_rad",
                "width_m", "mode", "class", "class_name", "particle_i", "particle_j", "bond",
                "sigma_pa", "tau_pa"]:
        assert col in c.columns, col
    assert s["step"].dtype == np.int64 and s["step"].is_monotonic_increasing
    assert c["step"].is_monotonic_increasing
    assert set(c["mode"].cat.categories) >= {"tensile", "shear"}
    # MPa in the log, Pa here: a concrete-like peak is 1e6..1e8 Pa.
    assert 1e6 < s["stress_pa"].max() < 1e8
    w, h = run.size_m
    assert ((c["x_m"] >= 0) & (c["x_m"] <= w) & (c["y_m"] >= -h * 0.01) & (c["y_m"] <= h)).all()


def test_against_report(run):
    r = run.report
    assert r is not None
    s, c = run.stress, run.cracks
    cr = r["cracks"]
    assert len(c) == cr["total"]
    assert (c["mode"] == "tensile").sum() == cr["tensile"]
    assert (c["mode"] == "shear").sum() == cr["shear"]
    for i, name in enumerate(itzdem.CLASS_NAMES):
        assert (c["class"] == i).sum() == cr[name], name
    last = s.iloc[-1]
    assert last["stress_pa"] == pytest.approx(r["final_stress_mpa"] * 1e6, rel=1e-12)
    assert last["strain"] == pytest.approx(r["final_strain"], rel=1e-12)
    assert len(s) == r["stress_samples"]
    assert len(run.particle_steps) == r["particle_frames"]
    assert run.stress["stress_pa"].max() == pytest.approx(r["peak_stress_mpa"] * 1e6, rel=1e-12)
    sp = r["specimen"]
    assert len(run.particles) == sp["particles"]
    assert len(run.bonds) == sp["bonds"]
    assert len(run.aggregates) == sp["aggregates"] == len(run.aggregate_polygons)
    # The approximations: `approximations` (schema 2) or the old `levers` alias.
    assert run.report["run"]["approximations"] == run.info["approximations"]
    assert run.info["steps"] == r["run"]["steps"]
    assert run.info["end_reason"] == r["run"]["end_reason"]
    assert run.info["ranks"] == r["run"].get("ranks")
    assert run.info["kernel"] == r["run"].get("kernel")


def test_against_the_rust_reader(run):
    e = expected(RUN)
    if e is None:
        pytest.skip("no expected.json (not run from cargo test)")
    s, c = run.stress, run.cracks
    assert len(c) == e["cracks"]
    assert len(s) == e["stress"]
    assert len(run.particles) == e["particles"]
    assert len(run.bonds) == e["bonds"]
    assert list(run.particle_steps) == e["particle_steps"]
    assert list(run.bond_steps) == e["bond_steps"]
    last = e["last_stress"]
    assert int(s["step"].iloc[-1]) == last["step"]
    assert s["strain"].iloc[-1] == last["axial_strain"]
    assert s["stress_pa"].iloc[-1] == last["axial_stress_mpa"] * 1e6
    assert int(s["cracks_total"].iloc[-1]) == last["cracks_total"]
    fc = e["first_crack"]
    if fc is not None:
        row = c.iloc[0]
        assert int(row["step"]) == fc["step"] and int(row["bond"]) == fc["bond"]
        assert row["x_m"] == fc["x"] and row["y_m"] == fc["y"]
        assert row["mode"] == {1: "tensile", 2: "shear"}[fc["mode"]]
    p = run.particles
    assert p["x_m"].iloc[0] == e["x0"] and p["radius_m"].iloc[-1] == e["radius_last"]
    assert int(run.bonds["i"].iloc[-1]) == e["bond_i_last"]
    assert int(run.bonds["j"].iloc[-1]) == e["bond_j_last"]
    assert run.pipeline_text == e["pipeline_toml"]
    f = run.particle_frame(-1)
    assert f["step"] == e["last_frame"]["step"]
    assert float(f["ux_m"][-1]) == e["last_frame"]["ux_last"]


def test_specimen_tables(run):
    p, b = run.particles, run.bonds
    assert list(p.columns) == ["radius_m", "x_m", "y_m", "phase", "itz_layer", "aggregate_id"]
    assert (p["radius_m"] > 0).all()
    assert set(p["phase"].unique()) <= {0, 1}
    assert ((p["aggregate_id"] >= 0) == (p["phase"] == 1)).all()
    assert (b["i"] < len(p)).all() and (b["j"] < len(p)).all()
    assert ((b["class"] >= 0) & (b["class"] <= 6)).all()
    assert (b["tensile_strength_pa"] > 1e5).all()
    a, v = run.aggregates, run.aggregate_vertices
    assert (a["area_m2"] > 0).all()  # counter-clockwise
    assert len(v) == a["vertices"].sum()
    assert run.pipeline_text.startswith("#") or "[specimen]" in run.pipeline_text
    assert "specimen" in run.pipeline


def test_frames_by_step_and_by_index(run):
    steps = run.particle_steps
    assert len(steps) >= 2 and (np.diff(steps) > 0).all()
    n = len(run.particles)
    for k in (0, len(steps) // 2, len(steps) - 1):
        a = run.particle_frame(k)
        b = run.particle_frame(step=int(steps[k]))
        assert a["step"] == b["step"] == steps[k]
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]), key
        for key in ("ux_m", "uy_m", "rotation_rad", "vx_m_s", "vy_m_s"):
            assert a[key].shape == (n,), key
    f = run.particle_frame(-1, positions=True)
    assert np.allclose(f["x_m"], run.particles["x_m"] + f["ux_m"])
    with pytest.raises(KeyError):
        run.particle_frame(step=int(steps[-1]) + 1)
    with pytest.raises(IndexError):
        run.particle_frame(len(steps))
    bsteps = run.bond_steps
    nb = len(run.bonds)
    a, b = run.bond_frame(len(bsteps) - 1), run.bond_frame(step=int(bsteps[-1]))
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert a["state"].shape == (nb,) and set(np.unique(a["state"])) <= {1, 2, 3}
    # Broken bonds of the last bond frame were all reported as cracks by then.
    broken = np.flatnonzero(a["state"] != 3)
    reported = set(run.cracks.loc[run.cracks["step"] <= a["step"], "bond"])
    assert set(broken) <= reported


def test_cut_log_opens_with_the_streaming_reader(run, tmp_path):
    src = Path(run.segments[0].path)
    data = src.read_bytes()
    cut = tmp_path / "run.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    r = itzdem.open(cut)
    assert r.truncated is not None
    s = r.stress
    assert 0 < len(s) < len(run.stress)
    pd.testing.assert_frame_equal(s, run.stress.iloc[: len(s)])
    assert len(r.cracks) <= len(run.cracks)
    steps = r.particle_steps
    assert 0 < len(steps) < len(run.particle_steps)
    a, b = r.particle_frame(len(steps) - 1), run.particle_frame(len(steps) - 1)
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_single_file_and_folder_agree(run):
    r = itzdem.open(Path(run.segments[0].path))
    pd.testing.assert_frame_equal(r.stress, run.stress)


@pytest.mark.skipif(not RESUMED, reason="ITZDEM_TEST_RESUMED not set")
def test_resumed_folder_reads_as_the_concatenation(run, tmp_path):
    chain = itzdem.open(RESUMED)
    assert [Path(s.path).name for s in chain.segments] == ["run.mcap", "run.1.mcap"]
    seg0 = itzdem.open(Path(RESUMED) / "run.mcap")
    seg1 = itzdem.open(Path(RESUMED) / "run.1.mcap")
    marker = chain._segment_marker(chain.segments[1])
    cut = marker.checkpoint_step
    for name in ("stress", "cracks"):
        a, b = getattr(seg0, name), getattr(seg1, name)
        cat = pd.concat([a[a["step"] <= cut], b], ignore_index=True)
        pd.testing.assert_frame_equal(getattr(chain, name), cat, check_categorical=False)
    s0 = seg0.particle_steps
    kept0 = [s for s in s0 if s < cut]
    kept0 += [s for s in s0 if s == cut][: marker.particle_frames_at_checkpoint]
    assert list(chain.particle_steps) == kept0 + list(seg1.particle_steps)
    # A resumed run is bitwise the run left alone (tests/resume.rs): the same tables.
    e = expected(RESUMED)
    if e is not None:
        assert len(chain.cracks) == e["cracks"] and len(chain.stress) == e["stress"]
        assert list(chain.particle_steps) == e["particle_steps"]
    if expected(RUN) is not None:  # the fresh run is the same pipeline, left alone
        pd.testing.assert_frame_equal(chain.stress, run.stress)
        pd.testing.assert_frame_equal(chain.cracks, run.cracks)
        assert list(chain.particle_steps) == list(run.particle_steps)
        k = len(kept0)  # the first frame of the resumed segment
        a, b = chain.particle_frame(k), run.particle_frame(k)
        for key in a:
            assert np.array_equal(a[key], b[key]), key
    # The segments copied elsewhere in the wrong order are refused.
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(Path(RESUMED) / "run.1.mcap", bad / "run.mcap")
    shutil.copy(Path(RESUMED) / "run.mcap", bad / "run.1.mcap")
    with pytest.raises(ValueError):
        itzdem.open(bad)
