"""Type stubs of the native module (built from python/src/lib.rs)."""

from typing import Any, Dict, List, Optional, Tuple

FINAL_CSV_HEADER: str
SUMMARY_HEADER: str
VERSION: str

class PdsphError(RuntimeError):
    """An error reported by pdsph; ``kind`` is "case", "invalid", "mesh", "unstable" or "output"."""

    kind: str

def run(
    path: Optional[str] = None,
    text: Optional[str] = None,
    name: Optional[str] = None,
    overrides: List[str] = ...,
    out: Optional[str] = None,
    final_csv: Optional[str] = None,
    threads: Optional[int] = None,
    steps: Optional[int] = None,
    checkpoint_every: Optional[int] = None,
    restart: Optional[str] = None,
    overwrite: bool = False,
    restart_with_changes: bool = False,
) -> Dict[str, Any]: ...
def sedov_radius(dim: int, energy: float, rho: float, t: float) -> float:
    """The Sedov–Taylor shock radius R = ξ₀ (E t²/ρ)^(1/(D+2)) for γ = 1.4 (D = 2 or 3)."""

class Session:
    def __init__(
        self,
        path: Optional[str] = None,
        text: Optional[str] = None,
        name: Optional[str] = None,
        overrides: List[str] = ...,
        threads: Optional[int] = None,
        restart: Optional[str] = None,
    ) -> None: ...
    def step(self, n: int) -> None: ...
    def run_until(self, t: float) -> None: ...
    @property
    def time(self) -> float: ...
    @property
    def end_time(self) -> float: ...
    @property
    def steps(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def dimension(self) -> int: ...
    @property
    def precision(self) -> str: ...
    @property
    def particles(self) -> int: ...
    @property
    def threads(self) -> int: ...
    @property
    def file(self) -> str: ...
    def summary(self) -> Dict[str, Any]: ...
    def columns(self) -> List[Tuple[str, str, bytearray]]: ...
    def write_frame(self, dir: str) -> str: ...
    def checkpoint(self, path: str) -> None: ...
    def write_final_csv(self, path: str) -> None: ...
