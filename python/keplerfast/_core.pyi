"""Type stubs of the Rust extension (private: use the `keplerfast` package)."""

from typing import Literal, TypedDict, final

import numpy as np
from numpy.typing import NDArray

# Every name the extension defines; stubtest checks this list against the binary.
__all__ = [
    "Engine",
    "check_params",
    "energy_drift",
    "engine_bytes",
    "invariants",
    "methods",
    "propagate_kepler",
    "kepler_solver_iterations",
    "simd_level",
    "system_table",
    "LANES",
    "STATUS_NAMES",
    "CHECK_INTERVAL",
]

LANES: int
STATUS_NAMES: list[str]
CHECK_INTERVAL: int

# Parameters by name, in any order; None leaves out an optional one.
_Params = list[tuple[str, float | None]]

class _ParamFacts(TypedDict):
    name: str
    domain: Literal["positive", "non_negative", "finite"]
    optional: bool

class _SystemFacts(TypedDict):
    dim: int
    params: list[_ParamFacts]
    conserved: list[str]
    centre: bool

@final
class Engine:
    def __new__(
        cls,
        system: str,
        params: _Params,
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
    def write_states(self, out: NDArray[np.float64], row: int) -> None: ...
    def statuses(self) -> tuple[NDArray[np.uint8], NDArray[np.uint64]]: ...
    def status_names(self, codes: NDArray[np.uint8]) -> NDArray[np.str_]: ...
    def monitor(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None: ...
    def snapshot(self) -> NDArray[np.float64]: ...
    def restore(self, data: NDArray[np.float64]) -> None: ...
    def set_events(self, events: list[tuple[str, int, float, int, bool]]) -> None: ...
    def set_output_times(self, times: NDArray[np.float64]) -> None: ...
    def take_events(
        self,
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]: ...

def invariants(
    system: str, params: _Params, y: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
def energy_drift(
    system: str,
    params: _Params,
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    ok: NDArray[np.bool_],
    fraction: float,
    floor: float,
) -> tuple[int, int, float]: ...
def methods(system: str, params: _Params) -> list[tuple[str, int | None, bool]]: ...
def check_params(system: str, params: _Params) -> None: ...
def engine_bytes(system: str, params: _Params, method: str, n: int) -> int: ...
def system_table() -> dict[str, _SystemFacts]: ...
def simd_level() -> str: ...
def propagate_kepler(
    gm: float, y0: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[NDArray[np.float64] | None, int]: ...
def kepler_solver_iterations(
    gm: float, y0: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[NDArray[np.uint32], NDArray[np.bool_]]: ...
