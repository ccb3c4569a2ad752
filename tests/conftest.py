"""Test configuration: the only place where global JAX configuration is changed (float64, the compilation cache).

float64 is enabled because the hydrodynamic checks compare against closed forms and a NumPy oracle
at 1e-10…1e-13 relative accuracy and use central finite differences, none of which float32
(eps ≈ 1.2e-7) can resolve. The library itself never changes JAX's configuration; float32 behaviour
is tested explicitly by passing float32 inputs (dtype in = dtype out).
"""

import atexit
import os
import shutil
import tempfile

# XLA's persistent compilation cache, in a fresh directory for this test session (removed at exit), shared with
# the subprocesses the tests start (CLI runs, notebooks, crash harness). Many tests compile the same programs:
# the default scene's run in the CLI tests, the notebooks and the scene tests; a module's programs again after
# `_release_compiled_programs` dropped them. A hit skips XLA's compilation (not the tracing). Set before `import
# jax`, which reads these at import; a session started with JAX_COMPILATION_CACHE_DIR set keeps the caller's.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="jaxfiber-tests-xla-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import gc  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module. A full run in one process compiles hundreds of
    programs; twice in three local full runs XLA then crashed (SIGSEGV) inside a compilation late in the run, a
    compilation that passes when its test module runs alone (`tests/hydro/test_linalg.py`). Modules share no
    compiled programs, so this costs nothing but bounds what one process holds."""
    yield
    jax.clear_caches()
    gc.collect()
