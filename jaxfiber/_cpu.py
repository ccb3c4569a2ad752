r"""`configure_cpu`: the CPU threading that small dense fiber problems need, set explicitly by the caller.

Why: jaxlib's CPU LAPACK kernels (the Cholesky, triangular solves and LU behind every mobility and constraint solve)
call the OpenBLAS bundled with SciPy, which by default starts one busy-waiting thread per core. For the matrices of
a fiber (tens to a few hundred rows) that pool buys nothing and, on a machine whose cores are shared (a laptop
running other work, CI, a loaded server), it stalls: one N = 20 FTS tsit5 step took 61 ms with the default
threading against 8 ms with one OpenBLAS thread at a load of ~4.5 on 2 cores (`benchmarks/README.md`, "Threads").
OpenBLAS's thread count can be changed at run time through its `*_set_num_threads` entry point, so this works
whenever it is called, also after JAX has started. The library never calls it by itself (it changes
process-wide state, also for NumPy and SciPy); the command line, the notebooks and the README's quick start do.

It also keeps freed memory in the process (`retain_freed_memory`). XLA's CPU programs allocate their buffers on
every call and free them at the end; glibc's malloc hands large freed blocks back to the kernel (those above its
mmap threshold, and free memory at the top of a heap beyond its trim threshold), so the next call page-faults and
zero-fills them again. For a dense FTS vector field at N = 160 (buffers of ~10 MB) that was 40 % of its time: 55 ms
against 32 ms with the thresholds raised, at no cost at N = 10 … 80 (single-threaded, one process each,
`benchmarks/README.md`, "Freed memory"). Larger blocks that XLA's worker threads allocate still go back (our
reading: a thread's own arena grows in heaps of at most 64 MB); sharing the main arena among all threads
(`shared_arena=True`) keeps those too, which made the FTS vector field at N = 240 and 400 and the FT one at N = 400
1.5–2× faster, but short chains measured 0–30 % slower at N = 10 and up to 2× at N = 40 with it (the threads then
contend for one arena), so it is opt-in, for long chains. The shared arena reaches only threads that have not
allocated yet: set it before the first JAX computation.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys

_SETTERS = (  # OpenBLAS as bundled by SciPy/NumPy wheels (32- and 64-bit integer builds), plain OpenBLAS, MKL
    "scipy_openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
    "openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "MKL_Set_Num_Threads",
)
_GETTERS = {
    "scipy_openblas_set_num_threads": "scipy_openblas_get_num_threads",
    "scipy_openblas_set_num_threads64_": "scipy_openblas_get_num_threads64_",
    "openblas_set_num_threads": "openblas_get_num_threads",
    "openblas_set_num_threads64_": "openblas_get_num_threads64_",
    "MKL_Set_Num_Threads": "MKL_Get_Max_Threads",
}


def _blas_libraries() -> list[str]:
    """Paths of the BLAS libraries NumPy and SciPy loaded (wheel-bundled ones, else what the process maps)."""
    import numpy
    import scipy.linalg.cython_lapack  # noqa: F401  (loads the LAPACK that jaxlib's CPU kernels call)

    paths = []
    for module in (numpy, sys.modules["scipy"]):
        root = os.path.dirname(os.path.dirname(module.__file__))
        name = module.__name__
        for pattern in (f"{name}.libs/*blas*", f"{name}/.dylibs/*blas*", f"{name}.libs/*mkl_rt*"):
            paths += sorted(glob.glob(os.path.join(root, pattern)))
    if not paths and os.path.exists("/proc/self/maps"):  # a system or conda BLAS
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "blas" in line or "mkl_rt" in line})
    return [p for p in paths if os.path.isfile(p)]


def set_blas_threads(threads: int) -> dict[str, int]:
    """Set the thread count of every OpenBLAS/MKL that NumPy and SciPy (hence jaxlib's LAPACK kernels) use, now.

    Returns `{library path: thread count read back}` for each library that has a setter (empty if none was found).
    """
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise ValueError(f"`threads` must be a positive integer, got {threads!r}.")
    done = {}
    for path in _blas_libraries():
        lib = ctypes.CDLL(path)  # already loaded: the same handle, nothing is loaded twice
        for setter in _SETTERS:
            fn = getattr(lib, setter, None)
            if fn is None:
                continue
            fn.argtypes, fn.restype = [ctypes.c_int], None
            fn(threads)
            getter = getattr(lib, _GETTERS[setter], None)
            if getter is not None:
                getter.restype = ctypes.c_int
            done[path] = getter() if getter is not None else threads
            break
    return done


# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8
_KEEP_BYTES = 1 << 30


def _jax_backend_started() -> bool:
    """Whether JAX has created its backends (and so XLA's thread pool); `False` if it cannot tell."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # a JAX without the helper: assume not
        return False


def retain_freed_memory(keep_bytes: int = _KEEP_BYTES, shared_arena: bool = False) -> dict:
    """Keep memory that XLA's CPU programs free in the process for their next call, instead of returning it to the
    kernel (glibc's malloc; module docstring): blocks below `keep_bytes` (bytes) from the heap, not from `mmap`, and
    no trimming of free heap memory below `keep_bytes`. With `shared_arena=True` also one malloc arena for all
    threads (faster for long chains, N ≳ 200 at FT and FTS; slower for short ones; set it before the first JAX
    computation, `"late"` says when it came after).

    The process then keeps its peak heap: memory freed after a large run is reused, not released to the system.

    Returns `{"set": {setting: accepted}, "late": bool, "skipped": reason or None}`; on a system without glibc, or
    with `GLIBC_TUNABLES` set (your choice stands), nothing is changed and `"skipped"` says why.
    """
    if not isinstance(keep_bytes, int) or isinstance(keep_bytes, bool) or not 0 < keep_bytes < 2**31:
        raise ValueError(f"`keep_bytes` must be an integer in [1, 2**31 - 1] (bytes), got {keep_bytes!r}.")
    out = {"set": {}, "late": False, "skipped": None}
    if "GLIBC_TUNABLES" in os.environ:
        out["skipped"] = "GLIBC_TUNABLES set in the environment"
        return out
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        out["skipped"] = "no glibc mallopt in this process (not glibc's malloc)"
        return out
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    out["late"] = _jax_backend_started()
    settings = [("trim_threshold", _M_TRIM_THRESHOLD, keep_bytes), ("mmap_threshold", _M_MMAP_THRESHOLD, keep_bytes)]
    if shared_arena:
        settings.insert(0, ("arena_max", _M_ARENA_MAX, 1))
    for name, param, value in settings:
        out["set"][name] = bool(mallopt(param, value))
    return out


def configure_cpu(threads: int = 1, retain_memory: bool = True, shared_arena: bool = False) -> dict:
    """Run the dense linear algebra of jaxfiber's CPU programs on `threads` BLAS threads (default one), and keep the
    memory they free for their next call (`retain_memory`; `shared_arena` for long chains: `retain_freed_memory`).

    Sets the thread count of the OpenBLAS (or MKL) that jaxlib's LAPACK kernels and NumPy/SciPy use, at run time:
    call it once, before or after the first JAX computation (with `shared_arena=True`: before). It leaves alone a
    BLAS whose thread count the environment already chose (`OPENBLAS_NUM_THREADS` or `MKL_NUM_THREADS` set) and
    XLA's own thread pool (`XLA_FLAGS`), which measured no faster single-threaded once BLAS was
    (`benchmarks/README.md`, "Threads"). Nothing else changes: not JAX's configuration (float64 stays your call),
    not the GPU.

    Returns what it did: `{"blas_threads": {library path: threads}, "skipped": reason or None, "memory": the result
    of retain_freed_memory (None with retain_memory=False)}`.
    """
    memory = retain_freed_memory(shared_arena=shared_arena) if retain_memory else None
    chosen = [v for v in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS") if v in os.environ]
    if chosen:
        reason = f"{chosen[0]}={os.environ[chosen[0]]} set in the environment"
        return {"blas_threads": {}, "skipped": reason, "memory": memory}
    done = set_blas_threads(threads)
    reason = None if done else "no OpenBLAS/MKL with a thread setter found"
    return {"blas_threads": done, "skipped": reason, "memory": memory}
