"""The example script `examples/sedov_sweep.py` runs and measures the Sedov–Taylor radius."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO


def test_sedov_sweep_example_tracks_the_exact_radius():
    r = subprocess.run(
        [sys.executable, str(REPO / "examples" / "sedov_sweep.py"), "--quick", "--no-plot",
         "--threads", "2"],
        capture_output=True, text=True, timeout=600, cwd=REPO,
    )
    assert r.returncode == 0, r.stderr
    rows = [line.split() for line in r.stdout.splitlines()[1:] if line.strip()]
    assert len(rows) == 12  # three spacings, four times
    dx, energy, t, radius, exact, error = rows[-1]
    # the finest lattice at the last time: within 8 % of R = ξ₀ (E t²/ρ)^¼
    assert float(dx) == 0.02 and float(t) == 0.04
    assert abs(float(exact) - 1.00402 * (float(t) ** 2) ** 0.25) < 1e-4
    assert abs(float(radius) / float(exact) - 1.0) < 0.08, r.stdout
