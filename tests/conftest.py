"""Test configuration: the only place where global JAX configuration is changed.

float64 is enabled because the hydrodynamic checks compare against closed forms and a NumPy oracle
at 1e-10…1e-13 relative accuracy and use central finite differences, none of which float32
(eps ≈ 1.2e-7) can resolve. The library itself never changes JAX's configuration; float32 behaviour
is tested explicitly by passing float32 inputs (dtype in = dtype out).
"""

import jax

jax.config.update("jax_enable_x64", True)
