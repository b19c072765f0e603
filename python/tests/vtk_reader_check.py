"""Frames in each of the ``[output] compression`` choices, read by VTK's own reader
(``vtkXMLUnstructuredGridReader``, what ParaView uses) and by pdsph's reader, against the
values the simulation holds.

A check to run by hand where the ``vtk`` package is installed (about 100 MB, which the
package's own test run does not download; its name keeps pytest from collecting it)::

    pip install vtk
    pytest python/tests/vtk_reader_check.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pdsph
from conftest import CASES

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402

COMPRESSIONS = ["zlib", "lz4", "none"]
COMPRESSOR = {"zlib": "vtkZLibDataCompressor", "lz4": "vtkLZ4DataCompressor", "none": None}

# Sod with 3840 + 256 = 4096 particles: each scalar Float64 array is exactly one 32 KiB
# compression block, the points exactly three
SOD_4096 = {"region.0.min": [-3.0], "region.1.max": [1.6]}
BURIED = CASES / "buried_charge_2d.toml"
SMALL_BURIED = {"region.0.min": [-0.012, -0.03], "region.0.max": [0.012, 0.0]}


def vtk_read(path: Path):
    """The grid VTK's XML reader makes of ``path``; fails on any error VTK reports."""
    reader = vtk.vtkXMLUnstructuredGridReader()
    errors = []
    reader.AddObserver("ErrorEvent", lambda obj, ev: errors.append(ev))
    reader.GetExecutive().AddObserver("ErrorEvent", lambda obj, ev: errors.append(ev))
    reader.SetFileName(str(path))
    reader.Update()
    assert not errors, f"VTK reported errors reading {path}"
    assert reader.GetErrorCode() == 0
    return reader.GetOutput()


def assert_same(grid, frame: pdsph.Frame) -> None:
    """VTK's grid holds exactly the frame's points and arrays."""
    n = len(frame)
    assert grid.GetNumberOfPoints() == n
    assert grid.GetNumberOfCells() == n
    points = vtk_to_numpy(grid.GetPoints().GetData())
    assert points.dtype == frame.points.dtype
    assert np.array_equal(points, frame.points)
    data = grid.GetPointData()
    names = [data.GetArrayName(k) for k in range(data.GetNumberOfArrays())]
    assert sorted(names) == sorted(frame.fields)
    for name in names:
        a = vtk_to_numpy(data.GetArray(name))
        assert a.dtype == frame[name].dtype, name
        assert np.array_equal(a.reshape(frame[name].shape), frame[name]), name
    # the frame time, as ParaView shows it
    t = grid.GetFieldData().GetArray("TimeValue")
    assert t is not None and t.GetValue(0) == frame.time


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_vtk_reads_each_compression_at_block_boundaries(tmp_path, compression):
    sim = pdsph.Simulation(
        CASES / "sod_1d.toml",
        overrides={**SOD_4096, "output.compression": compression},
    )
    assert len(sim) == 4096
    sim.step(3)
    path = sim.write_frame(tmp_path)
    text = path.read_text()
    tag = COMPRESSOR[compression]
    assert (f'compressor="{tag}"' in text) if tag else ("compressor=" not in text)
    frame = pdsph.read_vtu(path)
    f = sim.fields()
    o = np.argsort(frame["id"], kind="stable")
    assert np.array_equal(frame["density"][o], f["rho"])
    assert np.array_equal(frame.points[o, 0], f["x"])
    assert_same(vtk_read(path), frame)


@pytest.mark.parametrize("compression", COMPRESSIONS)
@pytest.mark.parametrize("precision", ["f64", "f32"])
def test_vtk_reads_the_soil_and_gas_fields_of_a_coupled_frame(tmp_path, compression, precision):
    sim = pdsph.Simulation(
        BURIED,
        overrides={**SMALL_BURIED, "precision": precision, "output.compression": compression},
    )
    sim.step(5)
    path = sim.write_frame(tmp_path)
    frame = pdsph.read_vtu(path)
    f = sim.fields()
    o = np.argsort(frame["id"], kind="stable")
    ty = np.float64 if precision == "f64" else np.float32
    assert np.array_equal(frame["stress"][o][:, 0], f["sxx"].astype(ty))
    assert np.array_equal(frame["velocity"][o][:, 1], f["vy"].astype(ty))
    assert_same(vtk_read(path), frame)
