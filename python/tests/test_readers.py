"""The readers of pdsph output against the values the simulation holds."""

from __future__ import annotations

import numpy as np
import pytest

import pdsph
from conftest import CASES, assert_bitwise

SOD = CASES / "sod_1d.toml"
BURIED = CASES / "buried_charge_2d.toml"
SMALL_BURIED = {"region.0.min": [-0.012, -0.03], "region.0.max": [0.012, 0.0]}


def by_id(frame: pdsph.Frame) -> np.ndarray:
    """The frame's storage order sorted by particle id (the fields' order)."""
    return np.argsort(frame["id"], kind="stable")


@pytest.mark.parametrize("precision", ["f64", "f32"])
def test_frames_hold_the_simulation_fields(tmp_path, precision):
    sim = pdsph.Simulation(BURIED, overrides={**SMALL_BURIED, "precision": precision})
    out = tmp_path / "frames"
    first = sim.write_frame(out)
    f0 = sim.fields()
    sim.step(4)
    second = sim.write_frame(out)
    f1 = sim.fields()
    assert first.name == "frame_000000.vtu" and second.name == "frame_000001.vtu"
    series = list(pdsph.read_series(out))
    assert [fr.time for fr in series] == [0.0, sim.time]
    assert [p for _, p in pdsph.read_pvd(out / "series.pvd")] == [first, second]
    ty = np.float64 if precision == "f64" else np.float32
    for frame, f in zip(series, (f0, f1)):
        o = by_id(frame)
        assert len(frame) == len(f["id"])
        assert np.array_equal(frame["id"][o], f["id"])
        assert np.array_equal(frame["kind"][o], f["kind"])
        assert frame.points.shape == (len(f["id"]), 3)
        assert frame.points.dtype == ty and frame["density"].dtype == ty
        for k, col in enumerate("xyz"):
            assert np.array_equal(frame.points[o, k], f[col].astype(ty))
        for name, col in [("density", "rho"), ("pressure", "p"), ("energy", "e"),
                          ("smoothing_length", "h"), ("damage", "damage")]:
            assert np.array_equal(frame[name][o], f[col].astype(ty)), name
        assert frame["velocity"].shape == (len(f["id"]), 3)
        assert np.array_equal(frame["velocity"][o, 0], f["vx"].astype(ty))
        assert np.array_equal(frame["displacement"][o, 1], f["uy"].astype(ty))
        # stress is the 3×3 tensor, row-major: xx at 0, xy at 1, yy at 4
        s = frame["stress"][o]
        assert np.array_equal(s[:, 0], f["sxx"].astype(ty))
        assert np.array_equal(s[:, 1], f["sxy"].astype(ty))
        assert np.array_equal(s[:, 4], f["syy"].astype(ty))
    # the stepped frame differs from the first: the reader did not read one file twice
    assert not np.array_equal(series[0]["velocity"], series[1]["velocity"])
    # summary.csv has one row per frame, as the simulation summed it
    summary = pdsph.read_summary(out / "summary.csv")
    assert list(summary["step"]) == [0, 4]
    assert summary["kinetic"][1] == sim.summary().kinetic
    assert summary["broken_bonds"].dtype == np.int64


def test_cli_frames_and_final_csv_agree(cli, tmp_path):
    out = tmp_path / "o"
    cli(["run", str(SOD), "--steps", "12", "--out", str(out), "--final-csv",
         str(tmp_path / "f.csv"), "--set", "output.interval=5e-4"])
    entries = pdsph.read_pvd(out / "series.pvd")
    assert len(entries) == 4  # t = 0, 5e-4, 1e-3 and the last step, 1.5e-3
    last = pdsph.read_vtu(entries[-1][1])
    assert last.time == entries[-1][0] == pytest.approx(1.5e-3, rel=1e-12)
    f = pdsph.read_final_csv(tmp_path / "f.csv")
    o = by_id(last)
    assert np.array_equal(last.points[o, 0], f["x"])
    assert np.array_equal(last["density"][o], f["rho"])
    assert np.array_equal(last["pressure"][o], f["p"])
    timings = pdsph.read_timings(out / "timings.csv")
    assert timings["total"][0] > 0.0


def test_pvtu_joins_its_pieces(tmp_path):
    sim = pdsph.Simulation(SOD)
    a = sim.write_frame(tmp_path / "a")
    sim.step(2)
    b = sim.write_frame(tmp_path / "b")
    pvtu = tmp_path / "joined.pvtu"
    pvtu.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="PUnstructuredGrid" version="0.1">\n'
        '<PUnstructuredGrid GhostLevel="0">\n'
        f'<Piece Source="{a.relative_to(tmp_path)}"/>\n<Piece Source="{b.relative_to(tmp_path)}"/>\n'
        "</PUnstructuredGrid>\n</VTKFile>\n"
    )
    fa, fb, joined = pdsph.read_vtu(a), pdsph.read_vtu(b), pdsph.read_frame(pvtu)
    assert len(joined) == 2 * len(sim)
    assert np.array_equal(joined.points, np.concatenate([fa.points, fb.points]))
    assert np.array_equal(joined["velocity"], np.concatenate([fa["velocity"], fb["velocity"]]))


def test_uncompressed_and_ascii_arrays(tmp_path):
    """The reader's other encodings: an uncompressed binary array (header and data
    encoded apart and together) and an ASCII one, written here by hand."""
    import base64
    import struct

    vals = np.array([1.5, -2.25, 3.0e-300], dtype="<f8")
    head = struct.pack("<Q", vals.nbytes)
    apart = base64.b64encode(head).decode() + base64.b64encode(vals.tobytes()).decode()
    together = base64.b64encode(head + vals.tobytes()).decode()
    xml = (
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
        'header_type="UInt64"><UnstructuredGrid><Piece NumberOfPoints="3" NumberOfCells="0">'
        '<PointData>'
        f'<DataArray type="Float64" Name="apart" format="binary">{apart}</DataArray>'
        f'<DataArray type="Float64" Name="together" format="binary">{together}</DataArray>'
        '<DataArray type="Int32" Name="n" format="ascii">4 5 6</DataArray>'
        '</PointData><Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">'
        '0 0 0 1 0 0 2 0 0</DataArray></Points></Piece></UnstructuredGrid></VTKFile>'
    )
    p = tmp_path / "hand.vtu"
    p.write_text(xml)
    fr = pdsph.read_vtu(p)
    assert np.array_equal(fr["apart"], vals) and np.array_equal(fr["together"], vals)
    assert list(fr["n"]) == [4, 5, 6] and fr["n"].dtype == np.int32
    assert list(fr.points[:, 0]) == [0.0, 1.0, 2.0] and fr.time == 0.0


def test_csv_reader_types_and_errors(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("time,gauge,name\n0e0,1,a\n2.5e-1,-3,b\n")
    g = pdsph.read_gauges(p)
    assert g["time"].dtype == np.float64 and list(g["time"]) == [0.0, 0.25]
    assert g["gauge"].dtype == np.int64 and list(g["gauge"]) == [1, -3]
    assert list(g["name"]) == ["a", "b"]
    p.write_text("a,b\n1,2\n3\n")
    with pytest.raises(ValueError, match="line 3 has 1 fields"):
        pdsph.read_csv(p)
    # a final CSV read back is the simulation's fields, bit for bit
    sim = pdsph.Simulation(SOD)
    sim.step(3)
    assert_bitwise(pdsph.read_final_csv(sim.write_final_csv(tmp_path / "f.csv")), sim.fields())


def test_read_gauges_reads_a_run_s_gauges_and_the_report_holds_their_peaks(tmp_path):
    text = SOD.read_text() + (
        '\n[[gauge]]\nname = "g"\nposition = [0.1]\nfields = ["pressure", "vx"]\n'
    )
    over = {"time.end": 2.5e-3, "output.vtk": False, "output.gauge_every": 4}
    rep = pdsph.run(text, overrides=over, out=tmp_path / "o", threads=1)
    g = pdsph.read_gauges(tmp_path / "o" / "gauges.csv")
    assert list(g) == ["step", "time", "g.pressure", "g.vx"]
    assert list(g["step"]) == [0, 4, 8, 12, 16, 20]
    # the right state at rest, before any wave reaches x = 0.1
    assert g["g.pressure"][0] == pytest.approx(0.1, rel=1e-9)
    assert g["g.vx"].dtype == np.float64
    peaks = {p["field"]: p for p in rep.gauges}
    assert set(peaks) == {"pressure", "vx"} and peaks["vx"]["gauge"] == "g"
    k = int(np.argmax(np.abs(g["g.pressure"])))
    assert peaks["pressure"]["value"] == g["g.pressure"][k]
    assert peaks["pressure"]["time"] == g["time"][k]
    assert peaks["pressure"]["step"] == g["step"][k]


@pytest.mark.parametrize("compression", ["zlib", "lz4", "none"])
def test_frames_read_back_in_each_compression(tmp_path, compression):
    # LZ4 blocks are decoded in Python where the lz4 package is missing
    sim = pdsph.Simulation(BURIED, overrides={**SMALL_BURIED, "output.compression": compression})
    sim.step(3)
    path = sim.write_frame(tmp_path)
    frame = pdsph.read_vtu(path)
    f = sim.fields()
    o = by_id(frame)
    for name, col in [("density", "rho"), ("pressure", "p"), ("damage", "damage")]:
        assert np.array_equal(frame[name][o], f[col]), name
    assert np.array_equal(frame["stress"][o][:, 4], f["syy"])
    assert np.array_equal(frame.points[o, 1], f["y"])
