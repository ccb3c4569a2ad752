"""Test configuration: the only place where global JAX configuration is changed.

float64 is enabled because the hydrodynamic checks compare against closed forms and a NumPy oracle
at 1e-10…1e-13 relative accuracy and use central finite differences, none of which float32
(eps ≈ 1.2e-7) can resolve. The library itself never changes JAX's configuration; float32 behaviour
is tested explicitly by passing float32 inputs (dtype in = dtype out).
"""

import jax

jax.config.update("jax_enable_x64", True)

# Work for issues 4 (rheology, studies, notebooks) and 5 (fitting, sweeps) is committed but not yet reviewed,
# wired into the CLI, or timed for CI; its tests join the default run once that is done.
collect_ignore = ["test_rheology.py", "test_notebooks.py", "test_fit.py", "test_sweep.py"]
