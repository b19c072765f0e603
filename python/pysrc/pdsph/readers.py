"""Readers of pdsph output: the CSV files, ``series.pvd`` and the ``.vtu``/``.pvtu`` frames.

Pure Python with NumPy (no VTK library needed). ``.vtu`` arrays are read as pdsph writes
them (inline base64 binary in zlib- or LZ4-compressed blocks, or uncompressed, with
``UInt64`` headers), and also with ``UInt32`` headers, or as ASCII. LZ4 blocks are decoded
by the ``lz4`` package where it is installed, else in Python (slower). Numbers in the CSV files are read with
Python's correctly rounded ``float``, so a value reads back to exactly the double pdsph
printed.
"""

from __future__ import annotations

import base64
import csv
import os
import struct
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

import numpy as np

PathLike = Union[str, "os.PathLike[str]"]

__all__ = [
    "Frame",
    "read_csv",
    "read_summary",
    "read_final_csv",
    "read_gauges",
    "read_timings",
    "read_pvd",
    "read_vtu",
    "read_pvtu",
    "read_frame",
    "read_series",
]


def _column(values: List[str]) -> np.ndarray:
    try:
        return np.array([int(v) for v in values], dtype=np.int64)
    except ValueError:
        pass
    try:
        return np.array([float(v) for v in values], dtype=np.float64)
    except ValueError:
        return np.array(values, dtype=object)


def read_csv(path: PathLike, as_frame: bool = False) -> Any:
    """Reads a CSV file with a header row into a dict of NumPy arrays, one per column.

    Columns whose every value is an integer become ``int64``, other numeric columns
    ``float64`` (exactly the doubles printed), the rest object arrays of strings. With
    ``as_frame=True`` the result is a ``pandas.DataFrame`` (pandas must be installed).
    """
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{os.fspath(path)}: empty file (no header row)")
    header, body = rows[0], [r for r in rows[1:] if r]
    for n, r in enumerate(body, start=2):
        if len(r) != len(header):
            raise ValueError(
                f"{os.fspath(path)}: line {n} has {len(r)} fields, the header {len(header)}"
            )
    cols = {name: _column([r[k] for r in body]) for k, name in enumerate(header)}
    if as_frame:
        import pandas as pd

        return pd.DataFrame(cols)
    return cols


def read_summary(path: PathLike, as_frame: bool = False) -> Any:
    """Reads ``summary.csv``: one row per frame (``step``, ``time``, the energies,
    momentum, ``max_speed``, ``broken_bonds``, ``free_particles``, ``soil_extent``,
    ``potential``, ``boundary_work``, ``absorbed``, ``contact``)."""
    return read_csv(path, as_frame)


def read_final_csv(path: PathLike, as_frame: bool = False) -> Any:
    """Reads the per-particle CSV of ``pdsph run --final-csv`` (the columns of
    :meth:`pdsph.Simulation.fields`, same names and values)."""
    return read_csv(path, as_frame)


def read_gauges(path: PathLike, as_frame: bool = False) -> Any:
    """Reads ``gauges.csv`` (``[[gauge]]`` of a case): ``step``, ``time`` and one
    ``<gauge>.<field>`` column per recorded field, as NumPy arrays (any CSV with a header
    row is read the same way)."""
    return read_csv(path, as_frame)


def read_timings(path: PathLike, as_frame: bool = False) -> Any:
    """Reads ``timings.csv`` (the Table 1 breakdown, seconds)."""
    return read_csv(path, as_frame)


def read_pvd(path: PathLike) -> List[Tuple[float, Path]]:
    """The (time, frame path) entries of a ParaView collection (``series.pvd``), in order,
    with the paths resolved against the collection's directory."""
    root = ET.parse(path).getroot()
    base = Path(path).parent
    out = []
    for ds in root.iter("DataSet"):
        out.append((float(ds.get("timestep", "0")), base / ds.get("file", "")))
    return out


@dataclass
class Frame:
    """One output frame: the particle positions, every point-data array and the time."""

    time: float
    """Simulation time (s), the file's ``TimeValue`` (0 when absent)."""
    points: np.ndarray
    """Positions, shape (n, 3)."""
    fields: Dict[str, np.ndarray] = field(default_factory=dict)
    """Point data by name: shape (n,) for scalars, (n, components) otherwise (vectors
    ``velocity``, ``displacement``; 3×3 tensors ``stress``, ``deformation_gradient`` as 9
    row-major components)."""
    path: Optional[Path] = None

    def __len__(self) -> int:
        return len(self.points)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]


_TYPES = {
    "Int8": "i1",
    "UInt8": "u1",
    "Int16": "i2",
    "UInt16": "u2",
    "Int32": "i4",
    "UInt32": "u4",
    "Int64": "i8",
    "UInt64": "u8",
    "Float32": "f4",
    "Float64": "f8",
}


def _b64(text: str) -> bytes:
    return base64.b64decode("".join(text.split()))


def _b64_len(nbytes: int) -> int:
    return 4 * ((nbytes + 2) // 3)


class _Decoder:
    def __init__(self, root: ET.Element, path: Path) -> None:
        self.path = path
        self.order = "<" if root.get("byte_order", "LittleEndian") == "LittleEndian" else ">"
        self.header = self.order + ("Q" if root.get("header_type", "UInt32") == "UInt64" else "I")
        self.hsize = struct.calcsize(self.header)
        compressor = root.get("compressor") or None
        if compressor not in (None, "vtkZLibDataCompressor", "vtkLZ4DataCompressor"):
            raise ValueError(
                f"{path}: compressor {compressor} is not supported (zlib, LZ4 or none)"
            )
        self.compressor = compressor
        self.zlib = compressor is not None  # blocks with a block header (either compressor)

    def bad(self, what: str) -> ValueError:
        return ValueError(f"{self.path}: {what}")

    def binary(self, text: str) -> bytes:
        """The bytes of an inline binary array: a header (the byte count, or the block
        count, sizes and compressed sizes) and the data, base64-encoded apart (as VTK and
        pdsph write them) or together."""
        text = "".join(text.split())
        h, word = self.hsize, self.header
        first = struct.unpack(word, _b64(text[: _b64_len(h)])[:h])[0]
        head_bytes = h * (3 + first) if self.zlib else h
        head_len = _b64_len(head_bytes)
        head = _b64(text[:head_len])[:head_bytes]
        if len(head) < head_bytes:
            raise self.bad("truncated array header")
        words = struct.unpack(word[0] + word[1] * (head_bytes // h), head)
        sizes = words[3:] if self.zlib else words[:1]
        total = sum(sizes)
        # encoded apart, the header ends in base64 padding (or needs none, and then both
        # encodings are the same text)
        if head_bytes % 3 == 0 or text[head_len - 1 : head_len] == "=":
            data = _b64(text[head_len:])
        else:
            data = _b64(text)[head_bytes:]
        if len(data) < total:
            raise self.bad("truncated array data")
        if not self.zlib:
            return data[:total]
        out, at = [], 0
        nblocks, block, last = words[0], words[1], words[2]
        for i, s in enumerate(sizes):
            if self.compressor == "vtkZLibDataCompressor":
                out.append(zlib.decompress(data[at : at + s]))
            else:
                most = last if i == nblocks - 1 and last else block
                out.append(_lz4_block(data[at : at + s], most, self))
            at += s
        return b"".join(out)

    def array(self, el: ET.Element) -> np.ndarray:
        ty = el.get("type", "")
        if ty not in _TYPES:
            raise self.bad(f"array {el.get('Name')!r} has unsupported type {ty!r}")
        dtype = np.dtype(self.order + _TYPES[ty])
        fmt = el.get("format", "ascii")
        text = el.text or ""
        if fmt == "ascii":
            return np.array(text.split(), dtype=np.float64).astype(dtype)
        if fmt == "binary":
            return np.frombuffer(self.binary(text), dtype=dtype).astype(dtype.newbyteorder("="))
        raise self.bad(f"array {el.get('Name')!r}: format {fmt!r} is not supported")


def _lz4_block(src: bytes, most: int, dec: "_Decoder") -> bytes:
    """One LZ4 block (the block format: sequences of a token, literals, a 2-byte offset
    and a match length) decompressed, at most ``most`` bytes."""
    try:
        import lz4.block  # type: ignore[import-not-found]

        return lz4.block.decompress(src, uncompressed_size=most) if src else b""
    except ImportError:
        pass
    dst = bytearray()
    i, n = 0, len(src)

    def length(base: int) -> int:
        nonlocal i
        while True:
            b = src[i]
            i += 1
            base += b
            if b != 255:
                return base

    try:
        while i < n:
            token = src[i]
            i += 1
            lit = token >> 4
            if lit == 15:
                lit = length(lit)
            dst += src[i : i + lit]
            i += lit
            if i >= n:
                break
            off = src[i] | (src[i + 1] << 8)
            i += 2
            ml = token & 15
            if ml == 15:
                ml = length(ml)
            ml += 4
            if off == 0 or off > len(dst):
                raise dec.bad("corrupt LZ4 block (offset outside the output)")
            start = len(dst) - off
            if off >= ml:
                dst += dst[start : start + ml]
            else:  # an overlapping match repeats the last `off` bytes
                pattern = bytes(dst[start:])
                dst += (pattern * (ml // off + 1))[:ml]
    except IndexError:
        raise dec.bad("truncated LZ4 block") from None
    if len(dst) > most:
        raise dec.bad("an LZ4 block is longer than its header says")
    return bytes(dst)


def _shape(a: np.ndarray, components: int, n: int, name: str, path: Path) -> np.ndarray:
    if a.size != components * n:
        raise ValueError(f"{path}: array {name!r} has {a.size} values for {components} x {n}")
    return a if components == 1 else a.reshape(n, components)


def read_vtu(path: PathLike) -> Frame:
    """Reads a ``.vtu`` frame: points, every point-data array and the ``TimeValue``."""
    path = Path(path)
    root = ET.parse(path).getroot()
    if root.get("type") != "UnstructuredGrid":
        raise ValueError(f"{path}: not a VTK UnstructuredGrid file")
    dec = _Decoder(root, path)
    time = 0.0
    for a in root.iter("DataArray"):
        if a.get("Name") == "TimeValue":
            time = float((a.text or "0").split()[0]) if a.get("format") == "ascii" else float(dec.array(a)[0])
            break
    pieces = root.findall("./UnstructuredGrid/Piece")
    if len(pieces) != 1:
        raise ValueError(f"{path}: expected 1 piece, found {len(pieces)}")
    piece = pieces[0]
    n = int(piece.get("NumberOfPoints", "0"))
    pts = piece.find("./Points/DataArray")
    points = np.zeros((n, 3)) if pts is None else _shape(dec.array(pts), 3, n, "Points", path)
    fields = {}
    pd = piece.find("./PointData")
    for a in [] if pd is None else pd.findall("DataArray"):
        name = a.get("Name", "")
        comps = int(a.get("NumberOfComponents", "1"))
        fields[name] = _shape(dec.array(a), comps, n, name, path)
    return Frame(time=time, points=points, fields=fields, path=path)


def read_pvtu(path: PathLike) -> Frame:
    """Reads a parallel ``.pvtu`` frame: its ``.vtu`` pieces joined in order. The time is
    the pieces' ``TimeValue``."""
    path = Path(path)
    root = ET.parse(path).getroot()
    if root.get("type") != "PUnstructuredGrid":
        raise ValueError(f"{path}: not a VTK PUnstructuredGrid file")
    parts = [read_vtu(path.parent / p.get("Source", "")) for p in root.iter("Piece")]
    if not parts:
        raise ValueError(f"{path}: no pieces")
    names = list(parts[0].fields)
    return Frame(
        time=parts[0].time,
        points=np.concatenate([p.points for p in parts]),
        fields={k: np.concatenate([p.fields[k] for p in parts]) for k in names},
        path=path,
    )


def read_frame(path: PathLike) -> Frame:
    """Reads a ``.vtu`` or ``.pvtu`` frame (chosen by the extension)."""
    return read_pvtu(path) if str(path).endswith(".pvtu") else read_vtu(path)


def read_series(path: PathLike) -> Iterator[Frame]:
    """The frames of a ``series.pvd`` (or of an output directory holding one), in order,
    each read when reached. The time of each frame is the collection's."""
    p = Path(path)
    if p.is_dir():
        p = p / "series.pvd"
    for t, f in read_pvd(p):
        frame = read_frame(f)
        frame.time = t
        yield frame
