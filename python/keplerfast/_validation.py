"""Checks of user input, run before any work starts. Each raises with a message that
names the parameter, the value and what is allowed."""

from __future__ import annotations

import functools
import math
import numbers
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray


def real(name: str, value: Any) -> float:
    """A real number (not a bool, not a string)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a real number, got {value!r} ({type(value).__name__})")
    return float(value)


def finite(name: str, value: Any) -> float:
    v = real(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    return v


def positive(name: str, value: Any) -> float:
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name}: must be finite and positive, got {v}")
    return v


def non_negative(name: str, value: Any) -> float:
    v = finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name}: must be finite and non-negative, got {v}")
    return v


#: The largest count the core takes (its step counters are 64-bit).
MAX_COUNT = 2**63 - 1


def count(name: str, value: Any, minimum: int = 0, maximum: int = MAX_COUNT) -> int:
    """A whole number in [minimum, maximum] (numpy integers welcome, floats and bools not)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name}: expected an integer, got {value!r} ({type(value).__name__})")
    v = int(value)
    if v < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {v}")
    if v > maximum:
        raise ValueError(f"{name}: must be an integer <= {maximum}, got {v}")
    return v


def real_array(name: str, value: Any) -> np.ndarray:
    """`value` as an array of real numbers, not yet converted (an ndarray is not copied);
    complex, object, string and boolean arrays are refused."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise TypeError(f"{name}: expected an array of real numbers ({exc})") from None
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected an array of real numbers, got dtype {arr.dtype}")
    return arr


def float_array(name: str, value: Any) -> NDArray[np.float64]:
    """A float64 array: real numeric input is converted (as numpy users expect)."""
    return np.asarray(real_array(name, value), dtype=np.float64)


def state_array(name: str, value: Any, dim: int) -> np.ndarray:
    """A non-empty real array `(..., dim)`, not yet converted, so that the memory a call
    will hold can be counted before any copy is made."""
    arr = real_array(name, value)
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise ValueError(
            f"{name}: expected shape (..., {dim}) (the last axis holds the state), got {arr.shape}"
        )
    if arr.size == 0:
        raise ValueError(f"{name}: the batch is empty (shape {arr.shape})")
    return arr


def finite_states(name: str, arr: np.ndarray) -> NDArray[np.float64]:
    """`state_array`'s result, finite, as a C-contiguous float64 array. No copy when the
    input already is aligned C-contiguous float64: nothing here writes to it (an unaligned
    buffer, e.g. from np.frombuffer, is copied)."""
    converted = np.require(arr, np.float64, ["C_CONTIGUOUS", "ALIGNED"])
    if not np.all(np.isfinite(converted)):
        bad = np.argwhere(~np.isfinite(converted))[0]
        raise ValueError(
            f"{name}: every value must be finite; found {converted[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return converted


def states(name: str, value: Any, dim: int) -> NDArray[np.float64]:
    """A finite state array `(..., dim)`, as a C-contiguous float64 array."""
    return finite_states(name, state_array(name, value, dim))


@functools.lru_cache(maxsize=1)
def physical_memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def address_space_headroom() -> int | None:
    """What the address-space limit (`ulimit -v`) leaves this process, or None without
    one: past it every allocation fails, whatever the physical memory."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return None
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/statm") as f:
            used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        used = 0
    return max(soft - used, 0)


def cgroup_headroom() -> int | None:
    """What the container's memory limit (cgroup v2 `memory.max`, or v1) leaves, or None
    without one."""
    found = _cgroup_limit()
    if found is None:
        return None
    limit, usage_file = found
    try:
        with open(usage_file) as f:
            usage = int(f.read().strip())
    except (OSError, ValueError):
        return None
    return max(limit - usage, 0)


@functools.lru_cache(maxsize=1)
def _cgroup_limit() -> tuple[int, str] | None:
    """The container's memory limit and the file of its current usage (read once: the
    limit does not change under a running process), or None without a limit."""
    for limit_file, usage_file in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        try:
            with open(limit_file) as f:
                text = f.read().strip()
        except OSError:
            continue
        if text == "max":
            return None
        try:
            limit = int(text)
        except ValueError:
            continue
        # v1 reports "no limit" as a huge number, past any machine's memory.
        return None if limit >= physical_memory_bytes() else (limit, usage_file)
    return None
