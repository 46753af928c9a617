"""Reads an XDMF time series with ParaView's XDMF3 reader and prints what it finds as JSON.

Usage: pvpython read_xdmf.py /absolute/path/to/file.xdmf
(ParaView 5.11 resolves the HDF5 file against the wrong directory when given a bare name.)
"""
import json
import sys

from paraview import servermanager
from paraview.simple import Xdmf3ReaderT

path = sys.argv[1]
reader = Xdmf3ReaderT(FileName=[path])
times = list(reader.TimestepValues) if reader.TimestepValues else [0.0]
out = {"times": times, "steps": []}
for t in times:
    reader.UpdatePipeline(t)
    data = servermanager.Fetch(reader)
    block = data.GetBlock(0) if data.IsA("vtkMultiBlockDataSet") else data
    pd = block.GetPointData()
    arrays = {}
    for i in range(pd.GetNumberOfArrays()):
        a = pd.GetArray(i)
        arrays[a.GetName()] = [a.GetNumberOfTuples(), a.GetNumberOfComponents()]
    bounds = block.GetBounds()
    out["steps"].append(
        {
            "cells": block.GetNumberOfCells(),
            "points": block.GetNumberOfPoints(),
            "cell_type": block.GetCellType(0),
            "arrays": arrays,
            "bounds": list(bounds),
        }
    )
print("VALSALVA_JSON " + json.dumps(out))
