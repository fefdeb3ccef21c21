"""Type stubs of the Rust extension (private: use the `keplerfast` package)."""

from typing import final

import numpy as np
from numpy.typing import NDArray

# Every name the extension defines; stubtest checks this list against the binary.
__all__ = ["Engine", "invariants", "methods", "propagate_kepler", "simd_level", "LANES", "STATUS_NAMES", "CHECK_INTERVAL"]

LANES: int
STATUS_NAMES: list[str]
CHECK_INTERVAL: int

@final
class Engine:
    def __new__(
        cls,
        system: str,
        params: list[tuple[str, float]],
        y0: NDArray[np.float64],
        dt: float,
        method: str,
        compensated: bool,
        monitor: bool,
    ) -> Engine: ...
    @property
    def len(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def steps_done(self) -> int: ...
    def advance(
        self,
        steps: int,
        save_every: int,
        out: NDArray[np.float64],
        row_offset: int,
        threads: int | None = None,
    ) -> None: ...
    def states(self) -> NDArray[np.float64]: ...
    def statuses(self) -> tuple[NDArray[np.uint8], NDArray[np.uint64]]: ...
    def monitor(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None: ...
    def snapshot(self) -> NDArray[np.float64]: ...
    def restore(self, data: NDArray[np.float64]) -> None: ...

def invariants(
    system: str, params: list[tuple[str, float]], y: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def methods(system: str, params: list[tuple[str, float]]) -> list[str]: ...
def simd_level() -> str: ...
def propagate_kepler(
    gm: float, y0: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[NDArray[np.float64], int]: ...
