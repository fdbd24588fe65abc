"""`Run`: one itzdem run (a log of one or more segments, and its folder's report)."""
from __future__ import annotations

import contextlib
import gc
import itertools
import json
import operator
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from . import _wire
from ._mcap import Schemas, Segment

CLASS_NAMES = ("aggregate", "itz1", "itz2", "itz3", "itz4", "itz5", "mortar")
_SEGMENT_NAME = re.compile(r"^run\.([1-9][0-9]*)\.mcap$")

# protobuf field -> (column, factor). Fields not listed keep their protobuf name.
_STRESS_COLUMNS = {
    "step": ("step", None),
    "time": ("time_s", None),
    "axial_strain": ("strain", None),
    "axial_stress_mpa": ("stress_pa", 1e6),
    "top_force": ("top_force_n", None),
    "bottom_force": ("bottom_force_n", None),
    "lateral_strain": ("lateral_strain", None),
    "cracks_total": ("cracks_total", None),
    "cracks_tensile": ("cracks_tensile", None),
    "cracks_shear": ("cracks_shear", None),
    "kinetic_energy": ("kinetic_energy_j", None),
    "unbalanced_force_ratio": ("unbalanced_force_ratio", None),
    "platen_velocity": ("platen_velocity_m_s", None),
}
_CRACK_COLUMNS = {
    "step": ("step", None),
    "time": ("time_s", None),
    "axial_strain": ("strain", None),
    "axial_stress": ("stress_pa", None),
    "x": ("x_m", None),
    "y": ("y_m", None),
    "normal_angle": ("normal_angle_rad", None),
    "width": ("width_m", None),
    "contact_class": ("class", None),
    "particle_i": ("particle_i", None),
    "particle_j": ("particle_j", None),
    "bond": ("bond", None),
    "sigma": ("sigma_pa", None),
    "tau": ("tau_pa", None),
}
_PARTICLE_FRAME = {
    "ux": "ux_m",
    "uy": "uy_m",
    "rot": "rotation_rad",
    "vx": "vx_m_s",
    "vy": "vy_m_s",
}
_BOND_FRAME = {
    "normal_force": "normal_force_n",
    "shear_force": "shear_force_n",
    "moment": "moment_n_m",
}


def segment_paths(folder) -> list[Path]:
    """`run.mcap`, then `run.K.mcap` by K, in `folder`."""
    folder = Path(folder)
    found = []
    for p in folder.iterdir():
        if p.name == "run.mcap":
            found.append((0, p))
        else:
            m = _SEGMENT_NAME.match(p.name)
            if m:
                found.append((int(m.group(1)), p))
    return [p for _k, p in sorted(found)]


@dataclass(frozen=True)
class _Cut:
    step: int
    frames_at: int


def _field_value(descriptor, msg, number: int, default=None):
    f = descriptor.fields_by_number.get(number)
    return getattr(msg, f.name) if f is not None else default


def _has_field(descriptor, msg, number: int) -> bool:
    """Whether the (optional) field `number` is in the schema and set in `msg`."""
    f = descriptor.fields_by_number.get(number)
    return f is not None and msg.HasField(f.name)


@contextlib.contextmanager
def _no_gc():
    """Pauses the cyclic garbage collector while many short-lived objects are made (it
    would otherwise run over and over, for nothing: protobuf messages hold no cycles)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _enum_labels(f) -> dict:
    """Enum value number -> lower-case name without the enum's own prefix (TENSILE ->
    'tensile', CRACK_MODE_UNSPECIFIED -> 'unspecified')."""
    prefix = re.sub(r"(?<!^)(?=[A-Z])", "_", f.enum_type.name).upper() + "_"
    return {
        v.number: (v.name[len(prefix) :] if v.name.startswith(prefix) else v.name).lower()
        for v in f.enum_type.values
    }


def _message_columns(desc, msgs: list, repeated_hook=None) -> dict:
    """Columns of the scalar fields of `msgs` (protobuf objects of one type): one C-level
    attribute getter per message and dtype, then one numpy array per column."""
    n = len(msgs)
    groups: dict = {}
    cols: dict = {}
    order = []
    for f in desc.fields:
        name = f.name
        order.append(name)
        if _wire.is_repeated(f):
            if repeated_hook is not None:
                cols.update(repeated_hook(name, msgs))
            continue
        if f.type == f.TYPE_MESSAGE:
            continue
        if f.type in (f.TYPE_STRING, f.TYPE_BYTES):
            cols[name] = [getattr(m, name) for m in msgs]
            continue
        if f.type in (f.TYPE_DOUBLE, f.TYPE_FLOAT):
            dt = np.float64
        elif f.type in (f.TYPE_UINT64, f.TYPE_FIXED64):
            dt = np.uint64
        else:
            dt = np.int64
        groups.setdefault(np.dtype(dt), []).append(f)
    for dt, fields in groups.items():
        names = [f.name for f in fields]
        get = operator.attrgetter(*names)
        flat = map(get, msgs) if len(names) > 1 else ((v,) for v in map(get, msgs))
        a = np.fromiter(itertools.chain.from_iterable(flat), dt, n * len(names))
        a = a.reshape(n, len(names))
        for c, f in enumerate(fields):
            if f.type == f.TYPE_ENUM:
                labels = _enum_labels(f)
                keys = sorted(labels)
                cols[f.name] = pd.Categorical.from_codes(
                    np.searchsorted(keys, a[:, c]), [labels[k] for k in keys]
                )
            else:
                cols[f.name] = a[:, c]
    return {k: cols[k] for k in order if k in cols} | {
        k: v for k, v in cols.items() if k not in order
    }


class Run:
    """An itzdem run: `itzdem.open(path)` with a `run.mcap`, a `run.K.mcap` or a run folder.

    A folder is read as one log from all its segments (`run.mcap`, `run.1.mcap`, ...: a run
    resumed from checkpoints), each step once, as `analyze DIR` reads it; `report.json` and
    `pipeline.toml` next to the log are read when present. Everything is read on first use:
    opening reads the summaries (and the `/segment` markers of resumed segments) only.
    """

    def __init__(self, path):
        path = Path(path)
        if path.is_dir():
            self.folder = path
            paths = segment_paths(path)
            if not paths:
                raise FileNotFoundError(f"{path}: no run log (run.mcap) in this folder")
        elif path.is_file():
            self.folder = path.parent
            paths = [path]
        else:
            raise FileNotFoundError(f"{path}: no such file or folder")
        self._schemas = Schemas()
        self.segments = [Segment(p, self._schemas) for p in paths]
        self._cuts = self._chain_cuts()

    def __repr__(self):
        names = ", ".join(os.path.basename(s.path) for s in self.segments)
        return f"<itzdem.Run {self.folder} [{names}]>"

    # -- the chain --------------------------------------------------------------------------

    def _segment_marker(self, seg: Segment):
        data = seg.first_small("/segment")
        if data is None:
            return None
        cls = seg.message_class("/segment")
        return cls.FromString(data)

    def _chain_cuts(self) -> list[_Cut | None]:
        segs = self.segments
        first = self._segment_marker(segs[0])
        last_index = first.index if first is not None else 0
        takes_over = []
        spec0 = segs[0].first_small("/specimen") if len(segs) > 1 else None
        for s in segs[1:]:
            m = self._segment_marker(s)
            if m is None:
                raise ValueError(
                    f"{s.path}: not a resumed segment (no /segment message), "
                    f"cannot follow {segs[0].path}"
                )
            spec = s.first_small("/specimen")
            if spec is not None and spec0 is not None and spec != spec0:
                raise ValueError(f"{s.path}: belongs to another run than {segs[0].path}")
            if m.index <= last_index:
                raise ValueError(
                    f"{s.path}: segment {m.index} given after segment {last_index}: "
                    "list the segments in order"
                )
            last_index = m.index
            takes_over.append(_Cut(m.checkpoint_step, m.particle_frames_at_checkpoint))
        # Segment k is cut where the earliest later segment takes over.
        cuts: list[_Cut | None] = [None] * len(segs)
        earliest = None
        for k in range(len(segs) - 1, -1, -1):
            cuts[k] = earliest
            if k > 0:
                c = takes_over[k - 1]
                if earliest is None or c.step < earliest.step:
                    earliest = c
        return cuts

    def _keep(self, k: int, steps: np.ndarray) -> np.ndarray:
        c = self._cuts[k]
        if c is None:
            return np.ones(len(steps), bool)
        return steps <= c.step

    @property
    def truncated(self) -> str | None:
        """Why the last segment is incomplete (a crash or a cut file), else None."""
        return self.segments[-1].truncated

    # -- small channels ---------------------------------------------------------------------

    def _columns_gc(self, topic: str, mapping: dict, repeated_hook=None) -> pd.DataFrame:
        parts = []
        for k, seg in enumerate(self.segments):
            datas = seg.small_messages(topic)
            if not datas:
                continue
            cls = seg.message_class(topic)
            desc = cls.DESCRIPTOR
            parse = cls.FromString
            msgs = [parse(d) for d in datas]
            n = len(msgs)
            cols = _message_columns(desc, msgs, repeated_hook)
            steps = cols["step"].astype(np.int64)
            keep = self._keep(k, steps)
            df = pd.DataFrame(cols)
            if not keep.all():
                df = df[keep]
            parts.append(df)
        if not parts:
            # No message: the same columns, empty.
            seg = next((g for g in self.segments if topic in g.topic_schema), None)
            if seg is None:
                return pd.DataFrame(columns=[c for c, _f in mapping.values()])
            desc = seg.message_class(topic).DESCRIPTOR
            parts.append(pd.DataFrame(_message_columns(desc, [], repeated_hook)))
        df = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
        df = df.reset_index(drop=True)
        rename = {}
        for proto, (col, factor) in mapping.items():
            if proto in df.columns:
                if factor is not None:
                    df[proto] = df[proto] * factor
                rename[proto] = col
        df = df.rename(columns=rename)
        if "step" in df.columns:
            df["step"] = df["step"].astype(np.int64)
        return df

    def _columns(self, topic: str, mapping: dict, repeated_hook=None) -> pd.DataFrame:
        with _no_gc():
            return self._columns_gc(topic, mapping, repeated_hook)

    @cached_property
    def stress(self) -> pd.DataFrame:
        """Every `/stress` sample: step, time_s, strain, stress_pa (compression positive),
        top_force_n, bottom_force_n (per metre of thickness), lateral_strain, cracks_total,
        cracks_tensile, cracks_shear, cracks_<class> (aggregate, itz1..itz5, mortar),
        kinetic_energy_j, unbalanced_force_ratio, platen_velocity_m_s."""

        def by_class(name, msgs):
            if name != "cracks_by_class":
                return {}
            n, w = len(msgs), len(CLASS_NAMES)
            get = operator.attrgetter(name)
            flat = np.fromiter(itertools.chain.from_iterable(map(get, msgs)), np.int64)
            if flat.size == n * w and all(len(v) == w for v in map(get, msgs)):
                a = flat.reshape(n, w)
            else:  # some samples without the per-class counts
                a = np.zeros((n, w), np.int64)
                for r, v in enumerate(map(get, msgs)):
                    if len(v) == w:
                        a[r] = list(v)
            return {f"cracks_{c}": a[:, i] for i, c in enumerate(CLASS_NAMES)}

        return self._columns("/stress", _STRESS_COLUMNS, by_class)

    @cached_property
    def cracks(self) -> pd.DataFrame:
        """Every `/cracks` message (one per bond break): step, time_s, strain, stress_pa,
        x_m, y_m, normal_angle_rad, width_m, mode ('tensile'/'shear'), class (0 aggregate,
        1..5 ITZ layer, 6 mortar), class_name, particle_i, particle_j, bond, sigma_pa, tau_pa."""
        df = self._columns("/cracks", _CRACK_COLUMNS)
        if "class" in df.columns:
            codes = df["class"].to_numpy().astype(np.int64)
            df["class_name"] = pd.Categorical.from_codes(
                np.where(codes < len(CLASS_NAMES), codes, -1), CLASS_NAMES
            )
        return df

    def _first_message(self, topic: str, segment: int = 0):
        seg = self.segments[segment]
        data = seg.first_small(topic)
        if data is None:
            return None, None
        return seg.message_class(topic).FromString(data), seg

    @cached_property
    def info(self) -> dict | None:
        """The `/run` message of the last segment (written when the run ends): steps,
        wall_seconds, threads, approximations, end_reason, timestep_s, version, ranks and
        kernel (None where the log predates them)."""
        seg = self.segments[-1]
        msgs = seg.small_messages("/run")
        if not msgs:
            return None
        cls = seg.message_class("/run")
        m = cls.FromString(msgs[-1])
        d = cls.DESCRIPTOR
        return {
            "steps": int(_field_value(d, m, 1, 0)),
            "wall_seconds": float(_field_value(d, m, 2, 0.0)),
            "threads": int(_field_value(d, m, 3, 0)),
            # Field 4: `levers` in older logs, `approximations` in newer ones.
            "approximations": list(_field_value(d, m, 4, [])),
            "end_reason": _field_value(d, m, 5, ""),
            "timestep_s": float(_field_value(d, m, 6, 0.0)),
            "version": _field_value(d, m, 7, ""),
            "ranks": int(m.ranks) if _has_field(d, m, 8) else None,
            "kernel": m.kernel if _has_field(d, m, 9) else None,
        }

    # -- the specimen -----------------------------------------------------------------------

    @cached_property
    def _specimen(self) -> dict:
        seg = self.segments[0]
        data = seg.first_small("/specimen")
        if data is None:
            raise ValueError(f"{seg.path}: no /specimen message")
        return _wire.decode_columns(data, seg.descriptor("/specimen"))

    @property
    def pipeline_text(self) -> str:
        """The pipeline TOML the run came from, verbatim as stored in the log."""
        return self._specimen["pipeline_toml"]

    @cached_property
    def pipeline(self) -> dict:
        """`pipeline_text` parsed (Python 3.11+, or with `tomli` installed)."""
        try:
            import tomllib
        except ImportError:  # Python < 3.11
            import tomli as tomllib
        return tomllib.loads(self.pipeline_text)

    @cached_property
    def pipeline_file_text(self) -> str | None:
        """`pipeline.toml` next to the log (a sweep's resolved pipeline), if present."""
        p = self.folder / "pipeline.toml"
        return p.read_text() if p.is_file() else None

    @property
    def seed(self) -> int:
        return int(self._specimen["seed"])

    @property
    def size_m(self) -> tuple[float, float]:
        """Specimen (width, height) in metres."""
        return float(self._specimen["width"]), float(self._specimen["height"])

    @cached_property
    def particles(self) -> pd.DataFrame:
        """One row per particle (index = particle id, the log's order): radius_m, x_m, y_m
        (at installation), phase (0 mortar, 1 aggregate), itz_layer (0 aggregate, 1..3 ITZ
        particle layers, 4 bulk mortar), aggregate_id (-1 for mortar)."""
        s = self._specimen
        df = pd.DataFrame(
            {
                "radius_m": np.array(s["radius"], np.float64),
                "x_m": np.array(s["x"], np.float64),
                "y_m": np.array(s["y"], np.float64),
                "phase": np.array(s["phase"], np.int8),
                "itz_layer": np.array(s["itz_layer"], np.int8),
                "aggregate_id": np.array(s["aggregate_id"], np.int32),
            }
        )
        df.index.name = "particle"
        return df

    @cached_property
    def bonds(self) -> pd.DataFrame:
        """One row per bond (index = bond id, as in `/cracks.bond` and the bond frames): i, j
        (particle ids), class (0 aggregate, 1..5 ITZ layer, 6 mortar), class_name,
        tensile_strength_pa, cohesion_pa."""
        s = self._specimen
        cls = np.array(s["bond_class"], np.int8)
        df = pd.DataFrame(
            {
                "i": np.array(s["bond_i"], np.int64),
                "j": np.array(s["bond_j"], np.int64),
                "class": cls,
                "class_name": pd.Categorical.from_codes(
                    np.where(cls < len(CLASS_NAMES), cls, -1), CLASS_NAMES
                ),
                "tensile_strength_pa": np.array(s["bond_tensile"], np.float64),
                "cohesion_pa": np.array(s["bond_cohesion"], np.float64),
            }
        )
        df.index.name = "bond"
        return df

    @cached_property
    def aggregate_polygons(self) -> list[np.ndarray]:
        """Each aggregate's vertices as an (n, 2) array of x_m, y_m, counter-clockwise, in
        the order of `aggregates`."""
        return [p["vertices"] for p in self._aggregate_list]

    @cached_property
    def _aggregate_list(self) -> list[dict]:
        seg = self.segments[0]
        desc = seg.descriptor("/specimen").fields_by_name["aggregates"].message_type
        out = []
        for raw in self._specimen["aggregates"]:
            p = _wire.decode_columns(raw, desc)
            p["vertices"] = np.column_stack(
                [np.array(p["vx"], np.float64), np.array(p["vy"], np.float64)]
            )
            out.append(p)
        return out

    @cached_property
    def aggregates(self) -> pd.DataFrame:
        """One row per aggregate polygon: id, size_class (0 coarse, 1 middle, 2 fine),
        centre_x_m, centre_y_m, radius_m (circumscribed), vertices (count), area_m2.
        The vertices themselves: `aggregate_polygons` or `aggregate_vertices`."""
        rows = []
        for p in self._aggregate_list:
            v = p["vertices"]
            x, y = v[:, 0], v[:, 1]
            area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
            rows.append(
                {
                    "id": int(p["id"]),
                    "size_class": int(p["size_class"]),
                    "centre_x_m": float(p["centre_x"]),
                    "centre_y_m": float(p["centre_y"]),
                    "radius_m": float(p["radius"]),
                    "vertices": len(v),
                    "area_m2": area,
                }
            )
        cols = ["id", "size_class", "centre_x_m", "centre_y_m", "radius_m", "vertices", "area_m2"]
        return pd.DataFrame(rows, columns=cols)

    @cached_property
    def aggregate_vertices(self) -> pd.DataFrame:
        """The polygons as one long table: aggregate (id), vertex (0..n-1), x_m, y_m."""
        parts = [
            pd.DataFrame(
                {
                    "aggregate": int(p["id"]),
                    "vertex": np.arange(len(p["vertices"])),
                    "x_m": p["vertices"][:, 0],
                    "y_m": p["vertices"][:, 1],
                }
            )
            for p in self._aggregate_list
        ]
        if not parts:
            return pd.DataFrame(columns=["aggregate", "vertex", "x_m", "y_m"])
        return pd.concat(parts, ignore_index=True)

    # -- the report -------------------------------------------------------------------------

    @cached_property
    def report(self) -> dict | None:
        """`report.json` next to the log, if present. `run.approximations` is filled from
        `run.levers` for reports written before the rename (both keys are then present)."""
        p = self.folder / "report.json"
        if not p.is_file():
            return None
        r = json.loads(p.read_text())
        run = r.get("run")
        if isinstance(run, dict):
            if "approximations" not in run and "levers" in run:
                run["approximations"] = run["levers"]
        return r

    # -- frames -----------------------------------------------------------------------------

    def _kept(self, k: int, topic: str) -> list[int]:
        """Indices of the frames of segment `k` that the chain keeps (all of them in a segment
        no later one takes over from, without reading any step)."""
        seg, c = self.segments[k], self._cuts[k]
        n = len(seg.frames(topic))
        if c is None:
            return list(range(n))
        out, at_cut = [], 0
        for i in range(n):
            st = seg.step_of(topic, i)
            if st < c.step:
                out.append(i)
            elif st == c.step:
                at_cut += 1
                if topic != "/particles" or at_cut <= c.frames_at:
                    out.append(i)
            else:
                break
        return out

    def _frame_index(self, topic: str) -> list[tuple[int, int]]:
        return [(k, i) for k in range(len(self.segments)) for i in self._kept(k, topic)]

    @cached_property
    def _particle_index(self):
        return self._frame_index("/particles")

    @cached_property
    def _bond_index(self):
        return self._frame_index("/bonds")

    def _steps(self, index, topic) -> np.ndarray:
        return np.array([self.segments[k].step_of(topic, i) for k, i in index], np.int64)

    @property
    def particle_steps(self) -> np.ndarray:
        """Steps of the `/particles` frames, in order (frame index = position here). The
        first call reads each frame's chunk up to its step."""
        return self._steps(self._particle_index, "/particles")

    @property
    def particle_frame_count(self) -> int:
        """Number of `/particles` frames (from the indexes only, no step read)."""
        return len(self._particle_index)

    @property
    def bond_frame_count(self) -> int:
        return len(self._bond_index)

    @property
    def particle_times_s(self) -> np.ndarray:
        """Log times of the `/particles` frames (simulation time, s), from the indexes only."""
        return np.array(
            [self.segments[k].frames("/particles")[i].log_time for k, i in self._particle_index],
            np.float64,
        ) * 1e-9

    @property
    def bond_steps(self) -> np.ndarray:
        """Steps of the `/bonds` frames, in order."""
        return self._steps(self._bond_index, "/bonds")

    def _pick(self, topic: str, index_list, what: str, index, step):
        if (index is None) == (step is None):
            raise TypeError(f"{what}: give exactly one of index= or step=")
        if step is not None:
            kept = None
            for k, seg in enumerate(self.segments):
                hits = seg.find_step(topic, int(step))
                if hits:
                    if self._cuts[k] is not None:
                        kept = set(self._kept(k, topic))
                        hits = [i for i in hits if i in kept]
                    if hits:
                        return k, hits[0]
            raise KeyError(f"no {what} at step {step}")
        n = len(index_list)
        if not -n <= index < n:
            raise IndexError(f"{what} {index} out of range ({n} frames)")
        return index_list[index]

    def particle_frame(
        self, index: int | None = None, *, step: int | None = None, positions: bool = False
    ) -> dict:
        """One `/particles` frame, by position in `particle_steps` (negative counts from the
        end) or by `step=`. Returns a dict: step, time_s, strain, and per particle (float32,
        the log's precision) ux_m, uy_m (displacement since the start of loading),
        rotation_rad, vx_m_s, vy_m_s; with `positions=True` also x_m, y_m (float64:
        installed position plus displacement; reads the specimen once). By index it reads and
        decompresses only the chunk that holds the frame; by step it bisects over the frames
        (a few chunk reads)."""
        k, i = self._pick("/particles", self._particle_index, "particle frame", index, step)
        seg = self.segments[k]
        ref = seg.frames("/particles")[i]
        buf, a, b = seg.frame_bytes("/particles", ref)
        m = _wire.decode_columns(buf, seg.descriptor("/particles"), a, b)
        out = {
            "step": int(m.get("step", 0)),
            "time_s": float(m.get("time", 0.0)),
            "strain": float(m.get("axial_strain", 0.0)),
        }
        for proto, name in _PARTICLE_FRAME.items():
            if proto in m:
                out[name] = np.array(m[proto], copy=True)
        for proto, arr in m.items():
            if isinstance(arr, np.ndarray) and proto not in _PARTICLE_FRAME:
                out[proto] = np.array(arr, copy=True)
        s = self._specimen if positions else None
        if s is not None and "ux_m" in out and len(out["ux_m"]) == len(s["x"]):
            out["x_m"] = np.asarray(s["x"], np.float64) + out["ux_m"]
            out["y_m"] = np.asarray(s["y"], np.float64) + out["uy_m"]
        return out

    def bond_frame(self, index: int | None = None, *, step: int | None = None) -> dict:
        """One `/bonds` frame, by position in `bond_steps` or by `step=`: step, time_s, and per
        bond (the order of `bonds`) state (uint8: 3 intact, 1 broken in tension, 2 in shear),
        normal_force_n (compression positive), shear_force_n, moment_n_m (float32)."""
        k, i = self._pick("/bonds", self._bond_index, "bond frame", index, step)
        seg = self.segments[k]
        ref = seg.frames("/bonds")[i]
        buf, a, b = seg.frame_bytes("/bonds", ref)
        m = _wire.decode_columns(buf, seg.descriptor("/bonds"), a, b)
        out = {
            "step": int(m.get("step", 0)),
            "time_s": float(m.get("time", 0.0)),
            "state": np.frombuffer(m.get("state", b""), np.uint8).copy(),
        }
        for proto, name in _BOND_FRAME.items():
            if proto in m:
                out[name] = np.array(m[proto], copy=True)
        for proto, arr in m.items():
            if isinstance(arr, np.ndarray) and proto not in _BOND_FRAME:
                out[proto] = np.array(arr, copy=True)
        return out

    # -- anything else ----------------------------------------------------------------------

    def message_counts(self) -> dict:
        """Messages per topic, over all segments (before the chain drops repeated steps)."""
        out: dict = {}
        for seg in self.segments:
            for t, n in seg.counts.items():
                out[t] = out.get(t, 0) + n
        return out

    def messages(self, topic: str, segment: int = 0):
        """Decoded protobuf messages of any topic (e.g. `/viz/cracks`) of one segment,
        through the official readers (`mcap` + `mcap-protobuf-support`), in log-time order
        for a finished file and in file order for one cut short."""
        from mcap.reader import NonSeekingReader, make_reader
        from mcap_protobuf.decoder import DecoderFactory

        seg = self.segments[segment]
        with open(seg.path, "rb") as f:
            if seg.summary is not None:
                r = make_reader(f, decoder_factories=[DecoderFactory()])
                yield from (m for _s, _c, _r, m in r.iter_decoded_messages(topics=[topic]))
                return
            r = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            try:
                for _s, _c, _r, m in r.iter_decoded_messages(
                    topics=[topic], log_time_order=False
                ):
                    yield m
            except Exception:  # noqa: BLE001 - the file ends there
                return


def open(path) -> Run:  # noqa: A001 - the package's entry point, `itzdem.open`
    """Opens a run: a `run.mcap` (or `run.K.mcap`) file, or a run folder (all its segments
    read as one log, plus report.json and pipeline.toml when present)."""
    return Run(path)
