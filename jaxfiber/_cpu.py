r"""`configure_cpu`: the CPU threading that small dense fiber problems need, set explicitly by the caller.

Why: jaxlib's CPU LAPACK kernels (the Cholesky, triangular solves and LU behind every mobility and constraint solve)
call the OpenBLAS bundled with SciPy, which by default starts one busy-waiting thread per core. For the matrices of
a fiber (tens to a few hundred rows) that pool buys nothing and, on a machine whose cores are shared (a laptop
running other work, CI, a loaded server), it stalls: one N = 20 FTS tsit5 step took 61 ms with the default
threading against 8 ms with one OpenBLAS thread at a load of ~4.5 on 2 cores (`benchmarks/README.md`, "Threads").
OpenBLAS's thread count can be changed at run time through its `*_set_num_threads` entry point, so this works
whenever it is called, also after JAX has started. The library never calls it by itself (it changes
process-wide state, also for NumPy and SciPy); the command line, the notebooks and the README's quick start do.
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


def configure_cpu(threads: int = 1) -> dict:
    """Run the dense linear algebra of jaxfiber's CPU programs on `threads` BLAS threads (default one).

    Sets the thread count of the OpenBLAS (or MKL) that jaxlib's LAPACK kernels and NumPy/SciPy use, at run time:
    call it once, before or after the first JAX computation. It leaves alone a BLAS whose thread count the
    environment already chose (`OPENBLAS_NUM_THREADS` or `MKL_NUM_THREADS` set) and XLA's own thread pool
    (`XLA_FLAGS`), which measured no faster single-threaded once BLAS was (`benchmarks/README.md`, "Threads").
    Nothing else changes: not JAX's configuration (float64 stays your call), not the GPU.

    Returns what it did: `{"blas_threads": {library path: threads}, "skipped": reason or None}`.
    """
    chosen = [v for v in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS") if v in os.environ]
    if chosen:
        return {"blas_threads": {}, "skipped": f"{chosen[0]}={os.environ[chosen[0]]} set in the environment"}
    done = set_blas_threads(threads)
    return {"blas_threads": done, "skipped": None if done else "no OpenBLAS/MKL with a thread setter found"}
