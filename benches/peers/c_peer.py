"""Plain-C reference peer (the "hardware limit"), compiled at harness run time.

`c_kernel.c` is built with the system C compiler into a temporary directory,
`cc -O3 -march=native -shared -fPIC -fno-math-errno -ffp-contract=off [-fopenmp]`,
and loaded with ctypes (ctypes releases the GIL during the call). -march=native is
right here only: this is the reference for what this very CPU can do, never a
build flag of the project.

No fast-math. The two extra flags change no result: -fno-math-errno only drops
sqrt's errno side effect (without it GCC will not vectorise the loops), and
-ffp-contract=off forbids silent FMA fusion (GCC's default for GNU C is to fuse),
matching Rust, which never contracts. `build(fp_contract=True)` allows FMAs.

Threads: OpenMP (`-fopenmp`) when the compiler accepts it, else pthreads.

Functions (all: y0 (n, 6) or (6,), steps >= 0, dt != 0; return PeerResult):
    leapfrog(y0, steps, dt, threads=1, *, gm=1.0, repeats=5, warmup=1)         SoA, vectorised
    yoshida4(y0, steps, dt, threads=1, *, gm=1.0, repeats=5, warmup=1)         SoA, vectorised
    leapfrog_scalar(y0, steps, dt, threads=1, *, gm=1.0, repeats=5, warmup=1)  one orbit at a time
    yoshida4_scalar(y0, steps, dt, threads=1, *, gm=1.0, repeats=5, warmup=1)  one orbit at a time
The timing is the kernel's own CLOCK_MONOTONIC time (the AoS<->SoA copy and the
ctypes call are outside it; they are O(n), the kernel O(n * steps)).
"""

from __future__ import annotations

import atexit
import ctypes
import os
import re
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .common import PeerResult, as_states, check_steps_dt, energy_error, YOSHIDA4_W0, YOSHIDA4_W1
from .timing import measure

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "c_kernel.c"

__all__ = ["available", "build", "leapfrog", "yoshida4", "leapfrog_scalar", "yoshida4_scalar",
           "BuildInfo", "find_compiler"]


@dataclass
class BuildInfo:
    compiler: str
    compiler_version: str
    flags: list[str]
    openmp: bool
    path: str
    block: int
    vector_report: str = ""
    notes: list[str] = field(default_factory=list)

    def vectorised_functions(self) -> dict[str, str]:
        """{C function: widest vector width GCC reports for a loop in it} (GCC only)."""
        src = SOURCE.read_text().splitlines()
        owner: list[str | None] = []
        current = None
        pat = re.compile(r"^(?:static\s+)?(?:inline\s+)?(?:__attribute__\(\(\w+\)\)\s+)?"
                         r"(?:static\s+)?(?:inline\s+)?\w+\s+\**(\w+)\(")
        for line in src:
            m = pat.match(line)
            if m:
                current = m.group(1)
            owner.append(current)
        out: dict[str, str] = {}
        for ln in self.vector_report.splitlines():
            m = re.match(r".*?:(\d+):\d+: optimized: loop vectorized using (\d+) byte vectors", ln)
            if not m:
                continue
            lineno, width = int(m.group(1)), int(m.group(2))
            fn = owner[lineno - 1] if 0 < lineno <= len(owner) else None
            if fn and width * 8 > int(out.get(fn, "0-bit").split("-")[0]):
                out[fn] = f"{width * 8}-bit"
        return out


_lock = threading.Lock()
_cache: dict[tuple, tuple[ctypes.CDLL, BuildInfo]] = {}
_tmpdirs: list[str] = []


@atexit.register
def _cleanup() -> None:
    for d in _tmpdirs:
        shutil.rmtree(d, ignore_errors=True)


def find_compiler() -> str | None:
    """$CC, else cc, gcc, clang on PATH."""
    cand = [os.environ.get("CC")] if os.environ.get("CC") else []
    cand += ["cc", "gcc", "clang"]
    for c in cand:
        path = shutil.which(c.split()[0]) if c else None
        if path:
            return c
    return None


def available(*, try_build: bool = True) -> str | None:
    """None if this peer can run, else a one-line reason.

    try_build=True compiles the kernels (once per process, cached) to be sure.
    """
    if find_compiler() is None:
        return "no C compiler on PATH (cc/gcc/clang): apt-get install gcc"
    if not SOURCE.exists():
        return f"{SOURCE.name} missing next to c_peer.py"
    if try_build:
        try:
            build()
        except Exception as exc:
            lines = [ln for ln in str(exc).splitlines() if ln.strip()]
            detail = next((ln for ln in lines if "error" in ln.lower()), lines[0] if lines else "")
            return f"C kernel failed to build: {detail.strip()[:200]}"
    return None


def _compile(cc: str, flags: list[str], out: Path, extra: list[str]) -> subprocess.CompletedProcess:
    cmd = cc.split() + flags + extra + [str(SOURCE), "-o", str(out), "-lm"]
    return subprocess.run(cmd, capture_output=True, text=True)


def build(*, fp_contract: bool = False, march_native: bool = True, openmp: bool | None = None,
          block: int | None = None, vector_width: int | None = None,
          force: bool = False) -> tuple[ctypes.CDLL, BuildInfo]:
    """Compile (once per option set) and load the kernels; return (lib, BuildInfo).

    openmp=None tries -fopenmp and falls back to -pthread; True requires OpenMP;
    False uses pthreads. block overrides KF_BLOCK (orbits per SoA block, default 256).
    vector_width=512 adds -mprefer-vector-width=512 (GCC keeps 256-bit vectors on most
    AVX-512 CPUs by default).
    """
    key = (fp_contract, march_native, openmp, block, vector_width)
    with _lock:
        if key in _cache and not force:
            return _cache[key]
        cc = find_compiler()
        if cc is None:
            raise RuntimeError(available(try_build=False))
        try:
            ver_full = subprocess.run(cc.split() + ["--version"], capture_output=True,
                                      text=True).stdout
        except OSError:
            ver_full = ""
        ver = ver_full.splitlines()[0] if ver_full else "?"
        tmp = tempfile.mkdtemp(prefix="kf-cpeer-")
        _tmpdirs.append(tmp)
        out = Path(tmp) / "libkfpeer.so"
        flags = ["-O3", "-shared", "-fPIC", "-fno-math-errno",
                 "-ffp-contract=" + ("fast" if fp_contract else "off")]
        if march_native:
            flags.insert(1, "-march=native")
        if block is not None:
            flags.append(f"-DKF_BLOCK={int(block)}")
        if vector_width is not None:
            flags.append(f"-mprefer-vector-width={int(vector_width)}")
        is_gcc = ("gcc" in ver_full.lower() or "free software foundation" in ver_full.lower()) \
            and "clang" not in ver_full.lower()
        report = Path(tmp) / "vec.txt"
        vec_flag = [f"-fopt-info-vec-optimized={report}"] if is_gcc else []
        notes: list[str] = []
        used_omp = False
        res = None
        if openmp in (None, True):
            res = _compile(cc, flags + ["-fopenmp"], out, vec_flag)
            if res.returncode == 0:
                used_omp = True
                flags = flags + ["-fopenmp"]
            elif openmp:
                raise RuntimeError(f"C peer: -fopenmp build failed:\n{res.stderr}")
            else:
                notes.append("OpenMP unavailable, using pthreads: " + res.stderr.strip()[:200])
        if not used_omp:
            res = _compile(cc, flags + ["-pthread"], out, vec_flag)
            if res.returncode != 0 and vec_flag:
                res = _compile(cc, flags + ["-pthread"], out, [])
            if res.returncode != 0:
                raise RuntimeError(f"C peer: build failed ({' '.join(flags)}):\n{res.stderr}")
            flags = flags + ["-pthread"]
        vec_text = report.read_text() if report.exists() else ""
        lib = ctypes.CDLL(str(out))
        _declare(lib)
        info = BuildInfo(compiler=cc, compiler_version=ver, flags=flags, openmp=used_omp,
                         path=str(out), block=int(lib.kf_block_size()),
                         vector_report=vec_text, notes=notes)
        # the C side's triple-jump weights (cbrt) against the Python ones (**(1/3))
        w1, w0 = lib.kf_yoshida_w1(), lib.kf_yoshida_w0()
        if (w1, w0) != (YOSHIDA4_W1, YOSHIDA4_W0):
            notes.append(f"C weights differ from Python's in the last bits: w1 {w1!r} vs "
                         f"{YOSHIDA4_W1!r}, w0 {w0!r} vs {YOSHIDA4_W0!r}")
        _cache[key] = (lib, info)
        return lib, info


def _declare(lib: ctypes.CDLL) -> None:
    dp = ctypes.POINTER(ctypes.c_double)
    L, D, I = ctypes.c_long, ctypes.c_double, ctypes.c_int
    for name in ("kf_leapfrog_soa", "kf_yoshida4_soa"):
        f = getattr(lib, name)
        f.argtypes = [dp] * 6 + [L, L, D, D, I]
        f.restype = D
    for name in ("kf_leapfrog_scalar", "kf_yoshida4_scalar"):
        f = getattr(lib, name)
        f.argtypes = [dp, L, L, D, D, I]
        f.restype = D
    for name in ("kf_yoshida_w1", "kf_yoshida_w0"):
        getattr(lib, name).restype = D
        getattr(lib, name).argtypes = []
    lib.kf_has_openmp.restype = I
    lib.kf_block_size.restype = I


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _run(kind: str, method: str, y0, steps, dt, threads, gm, repeats, warmup, build_kw) -> PeerResult:
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)
    threads = max(1, int(threads))
    lib, info = build(**(build_kw or {}))
    n = y.shape[0]
    fn = getattr(lib, f"kf_{method}_{kind}")

    if kind == "soa":
        def setup():
            return (np.ascontiguousarray(y.T),)  # (6, n): rows x, y, z, vx, vy, vz

        def call(soa):
            ns = fn(*(_ptr(soa[k]) for k in range(6)), n, steps, dt, float(gm), threads)
            if ns < 0:
                raise RuntimeError(f"C kernel {fn.__name__} failed")
            return ns * 1e-9, soa
    else:
        def setup():
            return (y.copy(),)

        def call(aos):
            ns = fn(_ptr(aos), n, steps, dt, float(gm), threads)
            if ns < 0:
                raise RuntimeError(f"C kernel {fn.__name__} failed")
            return ns * 1e-9, aos

    timing, out = measure(call, setup=setup, repeats=repeats, warmup=warmup, self_timed=True)
    final = np.ascontiguousarray(out.T) if kind == "soa" else out
    tname = f"{threads}t" + ("-omp" if info.openmp and threads > 1 else ("-pthreads" if threads > 1 else ""))
    return PeerResult(
        name=f"c-{method}-{kind}-{tname}", final=final, timing=timing, n=n, steps=steps, dt=dt,
        energy_error=energy_error(y, final, gm),
        info={"method": method, "layout": kind, "threads": threads,
              "force_evals_per_step": 3 if method == "yoshida4" else 1,
              "flags": " ".join(info.flags), "compiler": info.compiler_version,
              "openmp": info.openmp, "block": info.block, "notes": list(info.notes)},
    )


def leapfrog(y0, steps: int, dt: float, threads: int = 1, *, gm: float = 1.0,
             repeats: int = 5, warmup: int = 1, build_kw: dict | None = None) -> PeerResult:
    """SoA KDK leapfrog, vectorised over orbits, cached force (1 force eval/step)."""
    return _run("soa", "leapfrog", y0, steps, dt, threads, gm, repeats, warmup, build_kw)


def yoshida4(y0, steps: int, dt: float, threads: int = 1, *, gm: float = 1.0,
             repeats: int = 5, warmup: int = 1, build_kw: dict | None = None) -> PeerResult:
    """SoA Yoshida-4 triple jump of KDK leapfrogs, vectorised, 3 force evals/step."""
    return _run("soa", "yoshida4", y0, steps, dt, threads, gm, repeats, warmup, build_kw)


def leapfrog_scalar(y0, steps: int, dt: float, threads: int = 1, *, gm: float = 1.0,
                    repeats: int = 5, warmup: int = 1, build_kw: dict | None = None) -> PeerResult:
    """One orbit at a time (state in registers), KDK leapfrog, cached force."""
    return _run("scalar", "leapfrog", y0, steps, dt, threads, gm, repeats, warmup, build_kw)


def yoshida4_scalar(y0, steps: int, dt: float, threads: int = 1, *, gm: float = 1.0,
                    repeats: int = 5, warmup: int = 1, build_kw: dict | None = None) -> PeerResult:
    """One orbit at a time, Yoshida-4 triple jump of KDK leapfrogs."""
    return _run("scalar", "yoshida4", y0, steps, dt, threads, gm, repeats, warmup, build_kw)
