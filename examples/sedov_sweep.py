#!/usr/bin/env python3
"""Sedov–Taylor blast in 2D at several resolutions: the shock radius against the exact
R(t) = ξ₀ (E t² / ρ)^{1/4} (ξ₀ = 1.00402 for γ = 1.4).

Runs ``cases/sedov_2d.toml`` through the pdsph Python package at three lattice spacings
(the energy deposited within two spacings of the centre, as in the shipped case), measures
the shock radius as the peak of the radially binned density at a few times, prints the
error table and, when matplotlib is installed, plots R(t) against the exact radius.

    pip install ./python matplotlib
    python examples/sedov_sweep.py                # Δx = 0.02, 0.0133, 0.01 to t = 0.1
    python examples/sedov_sweep.py --quick        # coarser and shorter (seconds)
    python examples/sedov_sweep.py --energy 0.5 1 2   # an energy sweep at Δx = 0.01
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

import pdsph

CASE = Path(__file__).resolve().parent.parent / "cases" / "sedov_2d.toml"


def shock_radius(fields: Dict[str, np.ndarray], spacing: float, rmax: float = 0.5) -> float:
    """The radius of the peak of the radially binned density (bins of one spacing),
    refined by the parabola through the largest bin and its two neighbours."""
    r = np.hypot(fields["x"], fields["y"])
    nb = int(rmax / spacing)
    b = (r / rmax * nb).astype(int)
    keep = b < nb
    s = np.bincount(b[keep], weights=fields["rho"][keep], minlength=nb)
    c = np.bincount(b[keep], minlength=nb)
    prof = np.where(c > 0, s / np.maximum(c, 1), 0.0)
    k = 1 + int(np.argmax(prof[1:-1]))
    left, mid, right = prof[k - 1], prof[k], prof[k + 1]
    curv = left - 2.0 * mid + right
    off = 0.5 * (left - right) / curv if curv < 0.0 else 0.0
    return (k + 0.5 + off) * rmax / nb


def run_one(spacing: float, energy: float, times: List[float], threads: int | None
            ) -> List[Tuple[float, float]]:
    """(t, R) at each of ``times`` for one run."""
    sim = pdsph.Simulation(
        CASE,
        overrides={
            "region.0.spacing": spacing,
            "region.1.radius": 2.0 * spacing,
            "region.1.total_energy": energy,
            "time.end": times[-1],
        },
        threads=threads,
    )
    out = []
    for t in times:
        sim.run_until(t)
        out.append((sim.time, shock_radius(sim.fields(), spacing)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse lattices, to t = 0.04")
    ap.add_argument("--energy", type=float, nargs="+", help="sweep the energy instead")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--plot", default="sedov_sweep.png", help="figure file (needs matplotlib)")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args()

    end = 0.04 if args.quick else 0.1
    times = list(np.linspace(end / 4, end, 4))
    if args.energy:
        runs = [(0.02 if args.quick else 0.01, e) for e in args.energy]
    else:
        spacings = [0.04, 0.03, 0.02] if args.quick else [0.02, 0.04 / 3, 0.01]
        runs = [(dx, 1.0) for dx in spacings]

    results = {}
    print(f"{'dx':>8} {'E':>6} {'t':>8} {'R':>8} {'exact':>8} {'error':>8}")
    for dx, e in runs:
        rows = run_one(dx, e, times, args.threads)
        results[(dx, e)] = rows
        for t, r in rows:
            exact = pdsph.sedov_radius(2, e, 1.0, t)
            print(f"{dx:8.4f} {e:6.2f} {t:8.4f} {r:8.4f} {exact:8.4f} {100 * (r / exact - 1):+7.2f}%")

    if args.no_plot:
        return
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return
    fig, ax = plt.subplots(figsize=(6, 4))
    for (dx, e), rows in results.items():
        t, r = np.array(rows).T
        ax.plot(t, r, "o", label=f"pdsph Δx = {dx:.4g}, E = {e:g}")
        tt = np.linspace(0.0, end, 200)
        ax.plot(tt, [pdsph.sedov_radius(2, e, 1.0, x) for x in tt], "-", lw=0.8, color="grey")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("shock radius (m)")
    ax.set_title("Sedov–Taylor blast, 2D (lines: exact)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    print(f"plot written to {args.plot}")


if __name__ == "__main__":
    main()
