"""`jaxfiber.configure_cpu`: it sets the thread count of the BLAS behind jaxlib's CPU LAPACK kernels at run time
(after JAX has run a LAPACK call) and reads it back, in a fresh process (the test process's own threading is left
untouched); it leaves a BLAS alone whose thread count the environment chose; and it keeps freed memory in the
process (`retain_freed_memory`), which a fresh process shows by its resident memory after a large block is freed."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

import jaxfiber as jf

_SCRIPT = textwrap.dedent(
    """
    import ctypes, json, jax, jax.numpy as jnp
    import jaxfiber as jf
    jnp.linalg.cholesky(jnp.eye(3) * 2.0).block_until_ready()  # jaxlib's LAPACK (SciPy's OpenBLAS) is loaded
    out = jf.configure_cpu()
    import scipy, glob, os
    libs = glob.glob(os.path.join(os.path.dirname(scipy.__file__), "..", "scipy.libs", "libscipy_openblas*"))
    now = ctypes.CDLL(libs[0]).scipy_openblas_get_num_threads() if libs else None
    print(json.dumps({"out": out, "scipy_openblas_threads": now, "bundled": bool(libs)}))
    """
)


def test_configure_cpu_sets_one_blas_thread_at_run_time():
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    r = json.loads(done.stdout.strip().splitlines()[-1])
    if not r["bundled"]:
        pytest.skip("SciPy without its bundled OpenBLAS")
    assert r["out"]["skipped"] is None
    assert r["out"]["blas_threads"] and set(r["out"]["blas_threads"].values()) == {1}
    assert r["scipy_openblas_threads"] == 1


def test_configure_cpu_leaves_an_environment_choice_alone(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    out = jf.configure_cpu(retain_memory=False)  # this test process's malloc stays as it is
    assert out["blas_threads"] == {} and "OPENBLAS_NUM_THREADS=2" in out["skipped"]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_thread_count_is_named(bad):
    with pytest.raises(ValueError, match="positive integer"):
        jf._cpu.set_blas_threads(bad)


_MEMORY_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    import numpy as np
    import jaxfiber as jf

    def resident_mib():
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    out = jf._cpu.retain_freed_memory(shared_arena=True) if sys.argv[1] == "retain" else None
    base = resident_mib()
    block = np.ones(200 * 2**20 // 8)  # 200 MiB, touched
    del block
    import jax.numpy as jnp
    jnp.ones(3).block_until_ready()
    late = jf._cpu.retain_freed_memory(shared_arena=True) if sys.argv[1] == "retain" else None
    plain = jf.configure_cpu(threads=1)["memory"] if sys.argv[1] == "retain" else None
    print(json.dumps({"out": out, "late": late, "plain": plain, "kept_mib": resident_mib() - base}))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc (Linux)")
def test_retained_memory_stays_in_the_process_and_default_memory_goes_back():
    env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    kept = {}
    for mode in ("default", "retain"):
        cmd = [sys.executable, "-c", _MEMORY_SCRIPT, mode]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
        assert done.returncode == 0, done.stderr[-2000:]
        kept[mode] = json.loads(done.stdout.strip().splitlines()[-1])
    r = kept["retain"]
    if r["out"]["skipped"]:
        pytest.skip(r["out"]["skipped"])
    assert r["out"]["set"] == {"arena_max": True, "trim_threshold": True, "mmap_threshold": True}
    assert r["out"]["late"] is False and r["late"]["late"] is True  # before / after JAX's first computation
    assert r["plain"]["set"] == {"trim_threshold": True, "mmap_threshold": True}  # configure_cpu: no shared arena
    # glibc's default returns a freed 200 MiB block to the kernel (mmap); retained, it stays resident for reuse
    assert kept["default"]["kept_mib"] < 50, kept
    assert r["kept_mib"] > 150, kept


def test_retain_freed_memory_respects_glibc_tunables_and_names_bad_sizes(monkeypatch):
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.arena_max=2")
    out = jf._cpu.retain_freed_memory()
    assert out["set"] == {} and "GLIBC_TUNABLES" in out["skipped"]
    for bad in (0, -5, 2**31, 1.5, True):
        with pytest.raises(ValueError, match="keep_bytes"):
            jf._cpu.retain_freed_memory(bad)
