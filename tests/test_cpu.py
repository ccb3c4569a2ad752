"""`jaxfiber.configure_cpu`: it sets the thread count of the BLAS behind jaxlib's CPU LAPACK kernels at run time
(after JAX has run a LAPACK call) and reads it back, in a fresh process (the test process's own threading is left
untouched); it leaves a BLAS alone whose thread count the environment chose."""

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
    out = jf.configure_cpu()
    assert out["blas_threads"] == {} and "OPENBLAS_NUM_THREADS=2" in out["skipped"]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_thread_count_is_named(bad):
    with pytest.raises(ValueError, match="positive integer"):
        jf._cpu.set_blas_threads(bad)
