r"""A linearly implicit Rosenbrock-W step for stiff fibers, written as a diffrax solver.

**Why.** A stiff fiber (Young's modulus $E^* = E/(\eta\dot\gamma)$ of $10^4$–$10^9$) has elastic relaxation rates
$\lambda \propto E^*$ far above the flow rate. An explicit step must resolve them (steps $\propto E^*$); an implicit
step with a Newton iteration pays a Jacobian through the mobility solve at every iteration. A Rosenbrock-W method
solves one *linear* system per stage with a matrix $W = I - h\gamma J$ that is factorised once per step, and its
order conditions hold for *any* matrix $J$ (that is what "W" means): $J$ only has to carry the stiff part of the
problem for the step to be stable. A fiber's stiff part is known in closed form (`FlexibleFiber.stiff_jacobian`):
$J = B\,M_P\,\partial f^{el}/\partial y$, the projected mobility times the Hessian of the elastic energy, which costs
about one right-hand side. So a step costs ~5 right-hand sides whatever $E^*$ is, and the step size follows the
flow, not the stiffness.

**The method.** ROS34PW2 of Rang & Angermann (2005): 4 stages, order 3 with an embedded order-2 solution for the
error estimate, L-stable, stiffly accurate, a W-method of order 3. For an autonomous $\dot y = f(y)$ and step $h$:

$(I - h\gamma J)\,k_i = h f\big(y_0 + \sum_{j<i}\alpha_{ij}k_j\big) + hJ\sum_{j<i}\gamma_{ij}k_j$,
$y_1 = y_0 + \sum_i b_i k_i$, error $\sum_i (b_i - \hat b_i) k_i$.

The vector field must not depend on time explicitly (a fiber in a steady linear flow); the method's time-derivative
term is left out. Dense output is the cubic Hermite interpolant of $y_0, y_1, f(y_0), f(y_1)$; $f(y_1)$ is the first
stage of the next step (first same as last). Derivatives (fitting through a stiff run) flow through every stage
with $J$ held fixed: the method's order conditions do not depend on $J$, so leaving out $\partial J/\partial\theta$
changes a gradient only at the level of the local error (checked against finite differences in the tests). The
linear algebra is `hydro._linalg`'s LU, which never issues a batched
LAPACK call on CPU, so a `vmap` over runs (a sweep) is safe; everything is differentiable (adjoints through the step).

**Limit (measured).** The matrix is frozen at the start of a step while a fiber in flow turns: its stiff directions
turn by $\theta = \omega h$ within the step, and the mismatch $h\lambda\theta$ must stay O(1), so the steps still
shrink as $(\lambda\omega)^{-1/2}$ (about 1.6× more steps per decade of $E^*$, the same with the exact Jacobian).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from ..hydro._linalg import lu_factor, lu_solve

# ROS34PW2 (Rang & Angermann 2005), in the (alpha, gamma) form above.
_GAMMA = 0.43586652150845900
_ALPHA = (
    (),
    (0.87173304301691801,),
    (0.84457060015369423, -0.11299064236484185),
    (0.0, 0.0, 1.0),
)
_GAMMAS = (
    (),
    (-0.87173304301691801,),
    (-0.90338057013044082, 0.054180672388095326),
    (0.24212380706095346, -1.2232505839045147, 0.54526025533510214),
)
_B = (0.24212380706095346, -1.2232505839045147, 1.5452602553351020, 0.43586652150845900)
_B_HAT = (0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295)


def exact_jacobian(t, y, args, vector_field):
    """The exact Jacobian $\\partial f/\\partial y$ `(n, n)` of `vector_field(t, y, args)` at `y`, by forward mode
    (in the coordinates of `jax.flatten_util.ravel_pytree(y)`)."""
    flat, unravel = ravel_pytree(y)
    return jax.jacfwd(lambda z: ravel_pytree(vector_field(t, unravel(z), args))[0])(flat)


class RosenbrockW(dfx.AbstractAdaptiveSolver):
    """ROS34PW2, a 4-stage order-3 L-stable Rosenbrock-W method (see the module docstring).

    Attributes:
        jacobian: `jacobian(t, y, args) -> (n, n)` matrix approximating $\\partial f/\\partial y$ in the coordinates of
            `ravel_pytree(y)`, evaluated once per step; it must capture the stiff part of the problem. `None` uses
            the exact Jacobian by forward mode (one JVP per state component).
    """

    term_structure: ClassVar = dfx.ODETerm
    interpolation_cls: ClassVar = dfx.ThirdOrderHermitePolynomialInterpolation
    jacobian: Callable | None = eqx.field(static=True, default=None)

    def order(self, terms):
        return 3

    def error_order(self, terms):
        return 3

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def _matrix(self, terms, t0, y0, args):
        if self.jacobian is None:
            return exact_jacobian(t0, y0, args, terms.vf)
        return self.jacobian(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        f0 = solver_state
        h = t1 - t0
        flat0, unravel = ravel_pytree(y0)
        dtype = flat0.dtype
        jac = jax.lax.stop_gradient(self._matrix(terms, t0, y0, args)).astype(dtype)
        n = flat0.shape[0]
        w = jnp.eye(n, dtype=dtype) - (h * _GAMMA) * jac
        factor = lu_factor(w)

        def solve(rhs):  # W k = rhs, differentiable in rhs (W is held fixed: see the module docstring)
            return jax.lax.custom_linear_solve(
                lambda v: w @ v,
                rhs,
                solve=lambda _, r: lu_solve(factor, r),
                transpose_solve=lambda _, r: lu_solve(factor, r, trans=1),
            )

        def vf_flat(z):
            return ravel_pytree(terms.vf(t0, unravel(z), args))[0]

        f0_flat = ravel_pytree(f0)[0]
        ks = []
        for i in range(4):
            if i == 0:
                fi = f0_flat
            else:
                fi = vf_flat(flat0 + sum(a * k for a, k in zip(_ALPHA[i], ks, strict=True)))
            rhs = h * fi
            if i > 0:
                rhs = rhs + h * (jac @ sum(g * k for g, k in zip(_GAMMAS[i], ks, strict=True)))
            ks.append(solve(rhs))
        flat1 = flat0 + sum(b * k for b, k in zip(_B, ks, strict=True))
        # The embedded solution is not L-stable (its stability function tends to -0.48 at infinity), so its raw
        # difference overestimates the error in the stiff components whenever the state sits a little off the slow
        # manifold; filtering by W^-1 damps those components and leaves the slow ones unchanged to O(h).
        err = solve(sum((b - bh) * k for b, bh, k in zip(_B, _B_HAT, ks, strict=True)))
        y1 = unravel(flat1)
        f1 = terms.vf(t1, y1, args)
        k0 = jax.tree_util.tree_map(lambda v: h * v, f0)
        k1 = jax.tree_util.tree_map(lambda v: h * v, f1)
        dense_info = dict(y0=y0, y1=y1, k0=k0, k1=k1)
        return y1, unravel(err), dense_info, f1, dfx.RESULTS.successful
