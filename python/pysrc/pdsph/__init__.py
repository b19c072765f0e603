"""pdsph from Python: coupled state-based peridynamics (soil) and SPH (explosive gas).

Run a case end to end::

    import pdsph
    report = pdsph.run("cases/sod_1d.toml", overrides={"time.end": 0.05}, out="out/sod")
    print(report.last.total_energy, report.timings.total)

or step it yourself and look at the particles::

    sim = pdsph.Simulation("cases/sedov_2d.toml", threads=2)
    sim.run_until(0.05)
    f = sim.fields()               # NumPy arrays keyed by the --final-csv column names
    r = (f["x"] ** 2 + f["y"] ** 2) ** 0.5

Errors from pdsph (a bad case, an unstable run, unwritable output) raise
:class:`PdsphError`, a ``RuntimeError`` carrying pdsph's message.
"""

from ._core import (
    CaseLike,
    NeighbourStats,
    Overrides,
    RunReport,
    Simulation,
    Summary,
    Timings,
    override_strings,
    run,
)
from ._native import FINAL_CSV_HEADER, SUMMARY_HEADER, PdsphError, sedov_radius
from ._native import VERSION as __version__
from .readers import (
    Frame,
    read_csv,
    read_final_csv,
    read_frame,
    read_gauges,
    read_pvd,
    read_pvtu,
    read_series,
    read_summary,
    read_timings,
    read_vtu,
)

__all__ = [
    "CaseLike",
    "FINAL_CSV_HEADER",
    "Frame",
    "NeighbourStats",
    "Overrides",
    "PdsphError",
    "RunReport",
    "SUMMARY_HEADER",
    "Simulation",
    "Summary",
    "Timings",
    "__version__",
    "override_strings",
    "read_csv",
    "read_final_csv",
    "read_frame",
    "read_gauges",
    "read_pvd",
    "read_pvtu",
    "read_series",
    "read_summary",
    "read_timings",
    "read_vtu",
    "run",
    "sedov_radius",
]
