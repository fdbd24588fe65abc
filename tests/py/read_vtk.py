#!/usr/bin/env python3
"""Read an `analyze --vtk DIR` export back with the `vtk` package (ParaView's readers) and print
a JSON summary on stdout: per data set of DIR/run.pvd its time value, counts, and every point,
cell and field data array in full. Used by tests/viewers.rs:

    python tests/py/read_vtk.py DIR
"""
import json
import os
import sys
import xml.etree.ElementTree as ET

import vtk
from vtk.util.numpy_support import vtk_to_numpy


def arrays(data):
    out = {}
    for k in range(data.GetNumberOfArrays()):
        a = data.GetArray(k)
        out[a.GetName()] = {
            "type": a.GetDataTypeAsString(),
            "components": a.GetNumberOfComponents(),
            "values": vtk_to_numpy(a).reshape(-1).tolist(),
        }
    return out


def main(folder):
    pvd = ET.parse(os.path.join(folder, "run.pvd")).getroot()
    sets = []
    for ds in pvd.iter("DataSet"):
        r = vtk.vtkXMLPolyDataReader()
        r.SetFileName(os.path.join(folder, ds.get("file")))
        r.Update()
        if r.GetErrorCode() != 0:
            raise SystemExit(f"read_vtk: {ds.get('file')}: VTK error {r.GetErrorCode()}")
        o = r.GetOutput()
        lines = vtk_to_numpy(o.GetLines().GetConnectivityArray()).tolist()
        sets.append(
            {
                "file": ds.get("file"),
                "timestep": float(ds.get("timestep")),
                "points": o.GetNumberOfPoints(),
                "verts": o.GetNumberOfVerts(),
                "lines": o.GetNumberOfLines(),
                "line_points": lines,
                "xy": vtk_to_numpy(o.GetPoints().GetData())[:, :2].reshape(-1).tolist(),
                "point_data": arrays(o.GetPointData()),
                "cell_data": arrays(o.GetCellData()),
                "field_data": arrays(o.GetFieldData()),
            }
        )
    json.dump({"vtk": vtk.vtkVersion.GetVTKVersion(), "sets": sets}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
