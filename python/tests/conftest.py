"""Shared fixtures: the repository root, its cases and the `pdsph` command-line binary."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import List

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
CASES = REPO / "cases"


def cli_binary() -> Path:
    """`PDSPH_BIN` (set by the repository's `cargo test`), else a built binary of the repo."""
    env = os.environ.get("PDSPH_BIN")
    if env:
        return Path(env)
    for profile in ("release", "debug"):
        p = REPO / "target" / profile / "pdsph"
        if p.exists():
            return p
    pytest.skip("no pdsph binary: set PDSPH_BIN or run `cargo build --release`")


@pytest.fixture
def cli(tmp_path):
    """Runs `pdsph ARGS` in the repository root; fails the test on a non-zero exit."""

    def run(args: List[str]) -> subprocess.CompletedProcess:
        r = subprocess.run(
            [str(cli_binary()), *args], cwd=REPO, capture_output=True, text=True, timeout=600
        )
        assert r.returncode == 0, f"pdsph {' '.join(args)} failed:\n{r.stderr}"
        return r

    return run


def assert_bitwise(a: dict, b: dict) -> None:
    """Same keys in the same order, same dtypes, same bits (so -0.0 differs from 0.0 and NaN
    equals NaN)."""
    assert list(a) == list(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype, (k, x.dtype, y.dtype)
        assert x.shape == y.shape, (k, x.shape, y.shape)
        assert x.tobytes() == y.tobytes(), f"column {k} differs at {np.flatnonzero(x != y)[:5]}"
