"""Running cases and stepping simulations: the typed layer over the native module."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native

#: A case: the path of a case file, or the text of one (TOML).
CaseLike = Union[str, "os.PathLike[str]"]
#: ``--set`` overrides: a mapping of dotted keys to values, or ``"key=value"`` strings.
Overrides = Union[Mapping[str, Any], Sequence[str], None]

__all__ = [
    "CaseLike",
    "Overrides",
    "Summary",
    "Timings",
    "NeighbourStats",
    "RunReport",
    "Simulation",
    "run",
    "override_strings",
]


def _toml_value(v: Any) -> str:
    """A Python value as TOML text (the right-hand side of ``--set key=value``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)  # shortest text that reads back to the same double
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"override value {v!r} of type {type(v).__name__} has no TOML form")


def override_strings(overrides: Overrides) -> List[str]:
    """The ``key=value`` strings of ``pdsph run --set`` for ``overrides``.

    >>> override_strings({"time.end": 1e-3, "region.0.spacing": 0.002, "time.adapt_dt": True})
    ['time.end=0.001', 'region.0.spacing=0.002', 'time.adapt_dt=true']
    """
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        return [f"{k}={_toml_value(v)}" for k, v in overrides.items()]
    out = []
    for o in overrides:
        if not isinstance(o, str) or "=" not in o:
            raise TypeError(f"override {o!r}: expected a 'key=value' string")
        out.append(o)
    return out


def _case_args(case: CaseLike, name: Optional[str]) -> Dict[str, Any]:
    """``path=`` for a case file, ``text=`` for TOML text."""
    if isinstance(case, os.PathLike):
        return {"path": os.fspath(case)}
    if not isinstance(case, str):
        raise TypeError(f"case must be a path or TOML text, not {type(case).__name__}")
    looks_like_toml = "\n" in case or ("=" in case and not os.path.exists(case))
    if looks_like_toml:
        return {"text": case, "name": name or "<string>"}
    return {"path": case}


def _check_threads(threads: Optional[int]) -> Optional[int]:
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads = {threads!r}: must be an integer of at least 1")
    return int(threads)


def _fspath(p: Union[str, "os.PathLike[str]", None]) -> Optional[str]:
    return None if p is None else os.fspath(p)


@dataclass(frozen=True)
class Summary:
    """Global sums of one state (one row of ``summary.csv``)."""

    step: int
    """Steps taken."""
    time: float
    """Time (s)."""
    kinetic: float
    """Kinetic energy Σ ½ m v² (J)."""
    internal: float
    """SPH internal energy Σ m e (J)."""
    stored: float
    """PD stored (elastic) energy (J)."""
    dissipated: float
    """Energy dissipated by plasticity and artificial viscosity (J)."""
    total_energy: float
    """kinetic + internal + stored + dissipated + potential + absorbed + contact
    − boundary_work (J),
    the balance's total."""
    momentum: Tuple[float, float, float]
    """Total linear momentum Σ m v (unused components 0)."""
    momentum_scale: float
    """Σ m |v| (scale for judging momentum round-off)."""
    max_speed: float
    """Largest speed (m/s)."""
    broken_bonds: int
    """Broken PD bonds."""
    free_particles: int
    """PD particles set free (singular shape tensor)."""
    soil_extent: float
    """Largest distance of a soil particle from the soil's initial centroid (m)."""
    potential: float = 0.0
    """Gravitational potential energy relative to t = 0, −Σ m g·u (J)."""
    boundary_work: float = 0.0
    """Work done on the model by the prescribed motion of its boundaries (J)."""
    absorbed: float = 0.0
    """Energy taken out by the absorbing layer (J)."""
    contact: float = 0.0
    """Potential energy of the contact forces between unbonded soil particles (J)."""

    @classmethod
    def _from(cls, d: Mapping[str, Any]) -> "Summary":
        return cls(**{**d, "momentum": tuple(d["momentum"])})


@dataclass(frozen=True)
class Timings:
    """Wall-clock breakdown of a run (s), in the categories of the paper's Table 1."""

    linklist: float
    preprocess_others: float
    initialize: float
    sph_link: float
    sph_rates: float
    pd_acceleration: float
    solve_others: float
    solve: float
    total: float


@dataclass(frozen=True)
class NeighbourStats:
    """SPH neighbour-list statistics summed over the rate evaluations of a run."""

    evaluations: int
    entries: int
    members: int
    max_row: int
    inside: int


@dataclass(frozen=True)
class RunReport:
    """What a finished :func:`run` reports."""

    particles: int
    gas_particles: int
    soil_particles: int
    steps: int
    first: Summary
    """Summary of the initial (or restarted) state."""
    last: Summary
    """Summary of the final state."""
    timings: Timings
    frames: int
    """Frames written."""
    out: Optional[Path]
    threads: int
    interrupted: bool
    """Stopped (Ctrl-C) before the end time, with a checkpoint written."""
    neighbours: NeighbourStats = field(repr=False)
    gauges: List[Dict[str, Any]] = field(default_factory=list, repr=False)
    """Each gauge's peak of every field it records: dicts of ``gauge``, ``field``,
    ``value`` (the sample of largest magnitude), ``time`` and ``step``."""

    @classmethod
    def _from(cls, d: Mapping[str, Any]) -> "RunReport":
        return cls(
            particles=d["particles"],
            gas_particles=d["gas_particles"],
            soil_particles=d["soil_particles"],
            steps=d["steps"],
            first=Summary._from(d["first"]),
            last=Summary._from(d["last"]),
            timings=Timings(**d["timings"]),
            frames=d["frames"],
            out=None if d["out"] is None else Path(d["out"]),
            threads=d["threads"],
            interrupted=d["interrupted"],
            neighbours=NeighbourStats(**d["neighbours"]),
            gauges=list(d.get("gauges", [])),
        )


def run(
    case: CaseLike,
    overrides: Overrides = None,
    out: Union[str, "os.PathLike[str]", None] = None,
    threads: Optional[int] = None,
    *,
    final_csv: Union[str, "os.PathLike[str]", None] = None,
    steps: Optional[int] = None,
    checkpoint_every: Optional[int] = None,
    restart: Union[str, "os.PathLike[str]", None] = None,
    name: Optional[str] = None,
    overwrite: bool = False,
    restart_with_changes: bool = False,
) -> RunReport:
    """Runs a case end to end, as ``pdsph run`` does, and returns its report.

    Args:
        case: a case file's path, or the TOML text of a case.
        overrides: ``--set`` overrides, e.g. ``{"time.end": 1e-3, "region.0.spacing": 0.002}``.
        out: the output directory (frames, ``series.pvd``, ``summary.csv``,
            ``timings.csv``); no output when None.
        threads: threads of the run (all cores when None).
        final_csv: where to write the per-particle CSV of the final state.
        steps: stop after this many steps, whatever the end time.
        checkpoint_every: write ``checkpoint.ckpt`` in ``out`` every this many steps.
        restart: continue from this checkpoint.
        name: the name of a case given as text, in messages.
        overwrite: remove pdsph's own earlier results from ``out`` first (as
            ``--overwrite``); without it a directory holding results is refused.
        restart_with_changes: allow a restart whose case changes the physics (as
            ``--restart-with-changes``; the changes are recorded in ``out/restarts.txt``).

    Raises:
        PdsphError: the case is invalid, a file cannot be read or written, or the run went
            unstable; the message is pdsph's.
        KeyboardInterrupt: Ctrl-C, after the current step (and the checkpoint, with ``out``).
    """
    report = _native.run(
        **_case_args(case, name),
        overrides=override_strings(overrides),
        out=_fspath(out),
        final_csv=_fspath(final_csv),
        threads=_check_threads(threads),
        steps=steps,
        checkpoint_every=checkpoint_every,
        restart=_fspath(restart),
        overwrite=bool(overwrite),
        restart_with_changes=bool(restart_with_changes),
    )
    return RunReport._from(report)


class Simulation:
    """A case's simulation, stepped from Python.

    ``Simulation(case)`` sets up the particles, bonds and first rates of a case (a file's
    path or TOML text), as ``pdsph run`` does before its first step. Results are bit for bit
    those of ``pdsph run`` of the same case, on any number of threads.

    >>> sim = Simulation("cases/sod_1d.toml", overrides={"time.end": 1e-3})
    >>> sim.run_until(sim.end_time)
    >>> rho = sim.fields()["rho"]
    """

    def __init__(
        self,
        case: CaseLike,
        overrides: Overrides = None,
        threads: Optional[int] = None,
        *,
        restart: Union[str, "os.PathLike[str]", None] = None,
        name: Optional[str] = None,
    ) -> None:
        """Sets up ``case`` with ``overrides`` on ``threads`` threads (all cores when None).

        With ``restart``, the state continues from that checkpoint (written by
        :meth:`checkpoint` or by ``pdsph run --checkpoint-every``) of the same case.

        Raises:
            PdsphError: an invalid case or an unreadable or mismatched checkpoint.
        """
        self._native = _native.Session(
            **_case_args(case, name),
            overrides=override_strings(overrides),
            threads=_check_threads(threads),
            restart=_fspath(restart),
        )

    @classmethod
    def restart(
        cls,
        case: CaseLike,
        checkpoint: Union[str, "os.PathLike[str]"],
        overrides: Overrides = None,
        threads: Optional[int] = None,
    ) -> "Simulation":
        """The simulation of ``case`` continued from ``checkpoint`` (bit for bit)."""
        return cls(case, overrides, threads, restart=checkpoint)

    def step(self, n: int = 1) -> None:
        """Takes ``n`` steps, whatever the end time.

        Raises:
            PdsphError: the run went unstable (NaN, unphysical state, CFL violation).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n = {n!r}: must be a non-negative integer")
        self._native.step(int(n))

    def run_until(self, t: float) -> None:
        """Steps until time ``t`` (within half a step), as ``pdsph run`` does to its end."""
        t = float(t)
        if math.isnan(t):
            raise ValueError("t = nan: must be a number")
        self._native.run_until(t)

    def run(self) -> None:
        """Steps to the case's end time."""
        self._native.run_until(self.end_time)

    @property
    def time(self) -> float:
        """Current time (s)."""
        return self._native.time

    @property
    def end_time(self) -> float:
        """The case's end time (s), ``time.end``."""
        return self._native.end_time

    @property
    def steps(self) -> int:
        """Steps taken."""
        return self._native.steps

    @property
    def dt(self) -> float:
        """Current time step (s)."""
        return self._native.dt

    @property
    def dimension(self) -> int:
        """The case's dimension (1, 2 or 3)."""
        return self._native.dimension

    @property
    def precision(self) -> str:
        """``"f32"`` or ``"f64"``."""
        return self._native.precision

    @property
    def threads(self) -> int:
        """Threads the loops run on."""
        return self._native.threads

    def __len__(self) -> int:
        """Number of particles."""
        return self._native.particles

    def __repr__(self) -> str:
        return (
            f"<pdsph.Simulation {self._native.file!r}: {len(self)} particles, "
            f"{self.dimension}D {self.precision}, step {self.steps}, t = {self.time:.6g} s>"
        )

    def summary(self) -> Summary:
        """Global sums of the current state (energies, momentum, damage)."""
        return Summary._from(self._native.summary())

    def fields(self) -> Dict[str, np.ndarray]:
        """The particle fields, keyed by the column names of ``pdsph run --final-csv``.

        ``id``, ``kind`` (0 gas, 1 soil; int64) and ``x``, ``y``, ``z``, ``vx``, ``vy``,
        ``vz``, ``rho``, ``p``, ``e``, ``h``, ``ux``, ``uy``, ``uz``, ``damage``, ``sxx``,
        ``syy``, ``szz``, ``sxy``, ``syz``, ``sxz`` (float64, unused dimensions 0), one entry per
        particle in id order, with exactly the values the final CSV prints.
        """
        return {
            name: np.frombuffer(data, dtype=dtype)
            for name, dtype, data in self._native.columns()
        }

    def write_frame(self, directory: Union[str, "os.PathLike[str]"]) -> Path:
        """Writes a VTK frame of the current state into ``directory`` and returns its path.

        Frames go to ``frames/frame_NNNNNN.vtu`` with ``series.pvd`` and ``summary.csv``
        rewritten; successive frames into one directory form one series (read it with
        :func:`pdsph.read_series`).
        """
        return Path(self._native.write_frame(os.fspath(directory)))

    def checkpoint(self, path: Union[str, "os.PathLike[str]"]) -> Path:
        """Writes a checkpoint of the current state (for :meth:`restart` or
        ``pdsph run --restart``) and returns its path."""
        self._native.checkpoint(os.fspath(path))
        return Path(path)

    def write_final_csv(self, path: Union[str, "os.PathLike[str]"]) -> Path:
        """Writes the per-particle CSV of the current state, as ``pdsph run --final-csv``."""
        self._native.write_final_csv(os.fspath(path))
        return Path(path)
