#!/usr/bin/env python3
"""Decode EVERY message of an itzdem MCAP log with the official Python packages `mcap` and
`mcap-protobuf-support` (schemas come from the file itself; no generated code) and print a JSON
summary on stdout. Used by tests/python_reader.rs; also handy by hand:

    python tests/py/read_log.py run.mcap

A finished file is read through the summary (make_reader); if that fails (crashed or cut file),
the script falls back to NonSeekingReader with log_time_order=False, which yields messages as
they are read, and reports the error that ended the stream.
"""
import json
import struct
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def summarize(messages):
    out = {"counts": {}, "schemas": {}}
    stress, cracks, particles, bonds = [], 0, [], []
    crack_first = None
    viz = {"frames": 0}
    # segments: per message, the crack segments it draws; ids: the distinct entity ids.
    viz_cracks = {"updates": 0, "entities": 0, "segments": [], "ids": []}
    for schema, channel, _message, m in messages:
        topic = channel.topic
        out["counts"][topic] = out["counts"].get(topic, 0) + 1
        out["schemas"][topic] = [schema.name, schema.encoding, channel.message_encoding]
        if topic == "/specimen":
            out["specimen"] = {
                "particles": len(m.x),
                "bonds": len(m.bond_i),
                "seed": m.seed,
                "width": m.width,
                "x0": m.x[0] if len(m.x) else None,
            }
        elif topic == "/stress":
            stress.append(
                {
                    "step": m.step,
                    "axial_strain": m.axial_strain,
                    "axial_stress_mpa": m.axial_stress_mpa,
                    "cracks_total": m.cracks_total,
                    "cracks_by_class": list(m.cracks_by_class),
                }
            )
        elif topic == "/cracks":
            cracks += 1
            if crack_first is None:
                crack_first = {"step": m.step, "mode": m.mode, "x": m.x, "bond": m.bond}
        elif topic == "/particles":
            particles.append(
                {"step": m.step, "n": len(m.ux), "ux_last": m.ux[-1] if len(m.ux) else None}
            )
        elif topic == "/bonds":
            bonds.append({"step": m.step, "n": len(m.state), "n_force": len(m.normal_force)})
        elif topic == "/run":
            # Field 4 is `approximations`; logs of older versions name it `levers`.
            names = {f.name for f in m.DESCRIPTOR.fields}
            field = "approximations" if "approximations" in names else "levers"
            out["run"] = {
                "steps": m.steps,
                "end_reason": m.end_reason,
                "threads": m.threads,
                "approximations": list(getattr(m, field)),
                # Field 9, absent from older logs' schema.
                "kernel": m.kernel if "kernel" in names and m.HasField("kernel") else None,
            }
        elif topic == "/viz/particles":
            stride = m.point_stride
            npts = len(m.data) // stride if stride else 0
            fields = {f.name: [f.offset, f.type] for f in m.fields}
            if viz["frames"] == 0:
                x, y = struct.unpack_from("<ff", m.data, 0) if npts else (None, None)
                viz.update(
                    {
                        "point_stride": stride,
                        "points": npts,
                        "data_len": len(m.data),
                        "fields": fields,
                        "frame_id": m.frame_id,
                        "x0": x,
                        "y0": y,
                        "stamp_ns": m.timestamp.seconds * 10**9 + m.timestamp.nanos,
                    }
                )
            viz["frames"] += 1
        elif topic == "/viz/cracks":
            viz_cracks["updates"] += 1
            segments = 0
            for e in m.entities:
                viz_cracks["entities"] += 1
                if e.id not in viz_cracks["ids"]:
                    viz_cracks["ids"].append(e.id)
                for line in e.lines:
                    assert line.type == 2, "expected LINE_LIST"
                    segments += len(line.points) // 2
            viz_cracks["segments"].append(segments)
    out["stress"] = {
        "count": len(stress),
        "first": stress[0] if stress else None,
        "last": stress[-1] if stress else None,
    }
    out["cracks"] = {"count": cracks, "first": crack_first}
    out["particles"] = {
        "count": len(particles),
        "first": particles[0] if particles else None,
        "last": particles[-1] if particles else None,
    }
    out["bonds"] = {"count": len(bonds), "first": bonds[0] if bonds else None}
    out["viz_particles"] = viz
    out["viz_cracks"] = viz_cracks
    return out


def main():
    if len(sys.argv) != 2:
        print("usage: read_log.py LOG.mcap", file=sys.stderr)
        return 2
    path = sys.argv[1]
    result = None
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            # Materialize inside the with-block; a failure falls back to streaming below.
            result = summarize(list(reader.iter_decoded_messages()))
            result["reader"] = "seeking"
            result["error"] = None
    except Exception as e:  # noqa: BLE001 - any failure means "try the streaming reader"
        seeking_error = f"{type(e).__name__}: {e}"
        collected = []
        stream_error = None
        with open(path, "rb") as f:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            try:
                for item in reader.iter_decoded_messages(log_time_order=False):
                    collected.append(item)
            except Exception as e2:  # noqa: BLE001 - a cut file ends with an error
                stream_error = f"{type(e2).__name__}: {e2}"
        result = summarize(collected)
        result["reader"] = "nonseeking"
        result["error"] = stream_error
        result["seeking_error"] = seeking_error
    json.dump(result, sys.stdout, indent=1, sort_keys=True)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
