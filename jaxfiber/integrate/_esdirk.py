r"""The stiff path: an ESDIRK step whose Newton iteration refreshes the fiber's stiff Jacobian at every iterate.

**Why this method (measured, `benchmarks/bench_stiff.py`).** A stiff fiber ($E^* = E/(\eta\dot\gamma)$ of
$10^4$–$10^9$) relaxes its bonds and bends at rates $\lambda \propto E^*$ while it turns in the flow at rate
$\omega \sim \dot\gamma$. Explicit steps must resolve $\lambda$. Every method that *freezes* a matrix over a step
fails in a subtler way: the stiff directions (along and across each bond) turn with the fiber, by $\theta = \omega h$
within a step, and a frozen matrix mistakes the turned stiff force for a slow one. A linearly implicit
Rosenbrock-W step (`RosenbrockW`) and a chord (simplified Newton) iteration both then need steps that shrink as
$E^*$ grows: at N = 10, free drain, over one rotation, ROS34PW2 took 847 → 3693 steps from $E^* = 10^4$ to
$10^7$, a chord Kvaerno5 638 → 3993. With the matrix refreshed at every Newton iterate the cost is flat: Kvaerno5
117 → 123 steps, Kvaerno4 368 → 391, Kvaerno3 987 → 1015 over the same range. The matrix is cheap to refresh
because it is known in closed form: $J = B\,M_P\,\partial f^{el}/\partial y$ (`FlexibleFiber.stiff_jacobian`, the
projected mobility times the Hessian of the elastic energy), exact in its stiff part; what it leaves out (the change
of the mobility with the shape times the quasi-static forces, the flow) is O(1) and only slows Newton's
convergence by a factor O($h$).

**The method.** Kvaerno's ESDIRK 5(4) tableau (`diffrax.Kvaerno5.tableau`: explicit first stage, six implicit
stages with one diagonal $\gamma = 0.26$, stiffly accurate, L-stable, embedded order 4). Stage $i$ solves
$Z_i = y_0 + h\sum_{j<i} a_{ij}k_j + h\gamma f(Z_i)$ by Newton with $W = I - h\gamma J(Z)$ factorised at each
iterate (stopping when the scaled update is below `newton_tolerance` of the step controller's tolerance; no
early exit on the contraction rate and no divergence test, both measured to reject 3–4× more steps at
$E^* = 10^7$; holding the projected mobility over a step and refreshing only the Hessian took 38× more steps), and
takes $k_i = (Z_i - y_0 - h\sum_{j<i} a_{ij}k_j)/(h\gamma)$ from the stage equation, not from $f(Z_i)$, whose
stiff part would amplify the iteration's remainder by $E^*$. A stage that does not converge rejects the step (the
controller halves it). The error estimate $e = h\sum_j (b_j - \hat b_j)k_j$ is filtered by $W^{-1}$, which damps
its stiff components and leaves the slow ones unchanged to O(h); $W$ is the last stage's last Newton matrix (its
Jacobian at the iterate before the converged one, at $t_1$), which the stage returns.

**The step also controls the error of the elastic forces.** A stiff fiber's tension ($k_s$ × a bond strain ∝ 1/E*)
is the algebraic variable of the stiff limit, and the stress the rheology reads is mostly tension. The ESDIRK's stage
order (2) leaves it a relative error that shrinks with the step but not with E*, and that a state error estimate
cannot see: behind a 0.8 % tension error at E* = 1e7 lies a strain error of 4e-8 a, far below rtol·|y|. Measured at
N = 10, free drain, E* = 1e7, rtol 1e-6, one rotation (130 steps), against rtol 1e-10: the saved [η] 0.6 % off at
the flip and ⟨[η]⟩ 9e-4 off; the same with the steps pinned to every save (1.2e-3: not the interpolation), with the
Newton stop tightened to 1e-5 (4.5e-4), and at the same orientation angle (not a phase error). So the controller
also sees $\|J e\|_{rms}$, the velocity error the estimate's elastic force would drive (its stiff part is the
tension's error times the mobility), against `force_rtol` × the RMS velocity $\|f\|_{rms}$ + atol; it takes the
larger of the two scaled errors. The tension's relative error then follows `force_rtol` (per save ≈ force_rtol at
the flip); its default $\sqrt{\mathrm{rtol}}/2$ (5e-4 at rtol 1e-6) is what puts ⟨[η]⟩ within 1e-4 at the
default tolerance. Measured at N = 10, rtol 1e-6, E* = 1e3 … 1e7, every level: ⟨[η]⟩ 4e-6 – 7e-5 and period
1e-6 – 3.5e-6 off rtol 1e-10 (without: up to 9e-4 and 2.9e-5), at 161–269 steps (without: 115–164); at N = 20, FTS,
E* = 1e6: 297 steps against 278, the same wall time.

**Saved states stay on the slow manifold without pinning steps to the save times.** A polynomial through a turning
fiber cuts its chords: an interpolated state stretches the bonds by $\sim(\omega h)^4$, which at $E^* = 10^7$ is
20× the quasi-static bond strain, and its tension (∝ $E^*$ × strain) would be wrong. `StiffHermite` interpolates by
the cubic Hermite polynomial $\tilde y(t)$ and then relaxes its stiff part: it solves the quasi-static balance
$y = \tilde y + h\gamma\,(f(y) - \dot{\tilde y})$ by the stages' Newton iteration (same matrix, same stop, same
implicit derivative). A stiff component of rate $\lambda$ keeps $1/(1 + h\gamma\lambda)$ of its interpolation
error; a slow one moves by $h\gamma$ times the interpolant's derivative error, O($h^4$) like the interpolation
itself. The iteration is needed, not only its first step: from $\tilde y$ the elastic forces are $E^*$ times the
interpolation error, and the terms the Newton matrix leaves out (the change of the constraint projection and of
$\dot q(\omega)$ with the state, times those forces) are then not small. Measured at N = 6, free drain,
$E^* = 10^7$, 341 saves over 1.3 periods (110 steps): one Newton step left the stresslet of one save 2 % off and
⟨[η]⟩ 1.7e-3 off a tight run; converged, 3.4e-4 and 2.1e-5 (`tests/integrate/test_stiff.py`). A save whose
iteration does not converge keeps the first Newton step. It costs a few right-hand sides and factorisations per
saved state, against a full step (six stages of Newton) for a pinned save.

**Derivatives.** Each stage's Newton solve is differentiated implicitly (`jax.custom_jvp`): the tangent solves
$(I - h\gamma\,\partial f/\partial y)\,\dot Z = \dot b + h\gamma\,\partial f/\partial\theta\,\dot\theta$ with the
*exact* $\partial f/\partial y$ (Jacobian–vector products) by iterative refinement preconditioned by $W$
(`lax.custom_linear_solve`, so reverse mode transposes it), which converges at rate O($h$). So a gradient is the
derivative of the discrete solution, whatever approximation the Newton matrix makes. Forward and reverse mode
both work (tested with the default checkpointed adjoint and `direct`; `backsolve` is not tested), so `jax.grad`
through a stiff trajectory and `jaxfiber.fit` do. A saved state's relaxation is a stage solve too; the LU solves
outside them (the error filter) are `custom_linear_solve`s in their right-hand side. All LU
factorisations are `hydro._linalg`'s, which never issue a batched LAPACK call on CPU: a `vmap` over runs (a
sweep) is safe.

**Compile time.** Each call site of the vector field or the Jacobian is compiled anew (XLA inlines them), and the
derivative programs repeat each site in their tangent and transposed forms. So the program holds one Jacobian per
Newton loop: the loop returns its last Jacobian, which the error filter, the force error and the tangent solve's
preconditioner reuse, and a saved state's failed relaxation falls back to the first iterate the loop kept, not to a
Newton step of its own. Measured side by side at N = 5, free drain, 3 saves, one core each, against a Jacobian
evaluated again at the error estimate, in the tangent rule and in the fallback (`benchmarks/README.md`, session 11):
the forward solve 1.5 MB of StableHLO instead of 2.3 MB, traced in 6.0–6.5 s instead of 8.1–9.4 s and compiled in
16–18 s instead of 28–29 s; its reverse-mode gradient 7.1 MB instead of 11.0 MB, traced in 43 s instead of 94 s and
compiled in 144 s instead of 186 s.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from jaxtyping import Array

from ..hydro._linalg import lu_factor, lu_solve

_TABLEAU = dfx.Kvaerno5.tableau
_GAMMA = float(_TABLEAU.a_diagonal[1])
_STAGES = _TABLEAU.num_stages


def _padded(rows):
    """Lower-triangular rows of the tableau (stage i has i entries) → `(stages - 1, stages)` NumPy array."""
    out = np.zeros((_STAGES - 1, _STAGES))
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


_A, _PREDICTOR, _C = _padded(_TABLEAU.a_lower), _padded(_TABLEAU.a_predictor), np.asarray(_TABLEAU.c, float)


class _Config(eqx.Module):
    """The iteration's static settings (hashable: they key the compilation)."""

    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    newton_tolerance: float = eqx.field(static=True)
    max_iterations: int = eqx.field(static=True)
    refinement_tolerance: float = eqx.field(static=True)
    max_refinements: int = eqx.field(static=True)
    fallback_first: bool = eqx.field(static=True, default=False)


def _rms(v, scale):
    return jnp.sqrt(jnp.mean((v / scale) ** 2))


def _factor_matrix(j, hg):
    """LU of the Newton matrix $W = I - h\\gamma J$, held fixed under differentiation (the stage derivatives come from
    the implicit function theorem with the exact Jacobian, `_stage_jvp`)."""
    return lu_factor(jax.lax.stop_gradient(jnp.eye(j.shape[0], dtype=j.dtype) - hg * j))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2))
def _stage(vf, jac, cfg: _Config, base, z0, hg, args, skip):
    """Solve $Z = $ `base` $+ h\\gamma f(Z)$ by Newton from `z0`; returns `(Z, failed, J)`: `failed` 1.0 or 0.0, `J`
    the Jacobian at the last Newton iterate but one (what the error filter and the derivative's preconditioner
    reuse, so that the program holds one Jacobian per Newton loop; zero tangent). `skip` > 0 (an earlier stage of
    the step failed, so the step is rejected anyway): no iteration, failed, `J` = 0. A failed iteration returns
    `z0` or, with `cfg.fallback_first`, its first iterate.

    (`vf` and `jac` at the same iterate share their mobility and constraint factorisation: XLA merges the common
    work, measured 2.2 ms for both against 1.0 + 1.9 ms apart at N = 20 FTS.)"""

    def cond(c):
        return ~c[2] & ~c[3]

    def body(c):
        z, k, _, _, _, _, first = c
        j = jac(z, args).astype(z.dtype)
        dz = -lu_solve(_factor_matrix(j, hg), z - base - hg * vf(z, args))
        z = z + dz
        nrm = _rms(dz, cfg.atol + cfg.rtol * jnp.abs(z))
        # converged when the update is small. (Stopping earlier on the contraction, Hairer & Wanner IV.8, was
        # measured to leave enough error in the stiff components to triple the rejected steps at E* = 1e7.)
        done = nrm < cfg.newton_tolerance
        fail = ~done & ((k + 1 >= cfg.max_iterations) | ~jnp.isfinite(nrm))
        return z, k + 1, done, fail, nrm, j, jnp.where(k == 0, z, first)

    n = z0.shape[0]
    inf = jnp.asarray(jnp.inf, z0.dtype)
    init = (z0, 0, False, skip > 0, inf, jnp.zeros((n, n), z0.dtype), z0)
    z, _, _, fail, _, j, first = jax.lax.while_loop(cond, body, init)
    # a failed stage (its step is rejected) returns the finite guess, not the diverged iterate: the discarded step's
    # derivatives are multiplied by zero, and zero times a non-finite Jacobian would be NaN in reverse mode
    z = jnp.where(fail, first if cfg.fallback_first else z0, z)
    return z, fail.astype(z.dtype), jax.lax.stop_gradient(j)


def _refinement(lu, trans, cfg: _Config):
    """`solve(matvec, b)` for `lax.custom_linear_solve`: refinement $x \\leftarrow x + W^{-1}(b - Ax)$."""

    def solve(matvec, b):
        def cond(c):
            _, r, k = c
            return (k < cfg.max_refinements) & (jnp.linalg.norm(r) > cfg.refinement_tolerance * jnp.linalg.norm(b))

        def body(c):
            x, r, k = c
            x = x + lu_solve(lu, r, trans=trans)
            return x, b - matvec(x), k + 1

        x = lu_solve(lu, b, trans=trans)
        x, _, _ = jax.lax.while_loop(cond, body, (x, b - matvec(x), 0))
        return x

    return solve


@_stage.defjvp
def _stage_jvp(vf, jac, cfg, primals, tangents):
    base, z0, hg, args, skip = primals
    d_base, _, d_hg, d_args, _ = tangents
    z, fail, j = _stage(vf, jac, cfg, base, z0, hg, args, skip)
    fz, df = jax.jvp(lambda a: vf(z, a), (args,), (d_args,))
    rhs = d_base + d_hg * fz + hg * df
    lu = _factor_matrix(j, hg)  # the last Newton matrix, as the refinement's preconditioner

    def matvec(v):
        return v - hg * jax.jvp(lambda y: vf(y, args), (z,), (v,))[1]

    dz = jax.lax.custom_linear_solve(
        matvec, rhs, solve=_refinement(lu, 0, cfg), transpose_solve=_refinement(lu, 1, cfg)
    )
    return (z, fail, j), (dz, jnp.zeros_like(fail), jnp.zeros_like(j))


def _flat_functions(jacobian, static, unravel):
    """`(vf, jac)` of flat states `z` and `a = (t, arrays of (terms, args))`: the vector field and the stiff Jacobian.

    `a` travels as an argument, not in the closures (the time carries tangents under a checkpointed adjoint,
    diffrax's wrapped terms carry a traced direction, and a custom_jvp's non-differentiable arguments must not close
    over tracers); `static` is the non-array rest of `(terms, args)` (`eqx.partition`)."""

    def vf(z, a):
        terms_, args_ = eqx.combine(a[1], static)
        return ravel_pytree(terms_.vf(a[0], unravel(z), args_))[0]

    def jac(z, a):
        return jacobian(a[0], unravel(z), eqx.combine(a[1], static)[1])

    return vf, jac


class _Relaxation(eqx.Module):
    """The stiff relaxation of an interpolated state (module docstring); a pytree, so it travels in `dense_info`."""

    jacobian: Callable = eqx.field(static=True)
    cfg: _Config = eqx.field(static=True)
    terms: dfx.AbstractTerm
    args: object
    hg: Array

    def __call__(self, t, y, y_dot):
        flat, unravel = ravel_pytree(y)
        flat_dot = ravel_pytree(y_dot)[0]
        dynamic, static = eqx.partition((self.terms, self.args), eqx.is_array)
        vf, jac = _flat_functions(self.jacobian, static, unravel)
        a = (t, dynamic)
        # a failed iteration falls back to its first iterate (cfg.fallback_first)
        z, _, _ = _stage(vf, jac, self.cfg, flat - self.hg * flat_dot, flat, self.hg, a, jnp.zeros((), flat.dtype))
        return unravel(z)


class StiffHermite(dfx.AbstractLocalInterpolation):
    """Cubic Hermite dense output of `StiffESDIRK`, relaxed onto the slow manifold (module docstring)."""

    t0: Array
    t1: Array
    y0: object
    y1: object
    k0: object
    k1: object
    relax: _Relaxation

    def evaluate(self, t0, t1=None, left=True):
        del left
        if t1 is not None:
            return jax.tree.map(lambda a, b: a - b, self.evaluate(t1), self.evaluate(t0))
        h = self.t1 - self.t0
        s = (t0 - self.t0) / h

        def value(y0, y1, k0, k1):
            return (
                (2 * s**3 - 3 * s**2 + 1) * y0
                + (s**3 - 2 * s**2 + s) * k0
                + (-2 * s**3 + 3 * s**2) * y1
                + (s**3 - s**2) * k1
            )

        def rate(y0, y1, k0, k1):
            return (
                (6 * s**2 - 6 * s) * y0
                + (3 * s**2 - 4 * s + 1) * k0
                + (-6 * s**2 + 6 * s) * y1
                + (3 * s**2 - 2 * s) * k1
            ) / h

        parts = (self.y0, self.y1, self.k0, self.k1)
        return self.relax(t0, jax.tree.map(value, *parts), jax.tree.map(rate, *parts))


class StiffESDIRK(dfx.AbstractAdaptiveSolver):
    """Kvaerno's ESDIRK 5(4) with a Newton iteration on the fiber's refreshed stiff Jacobian (module docstring).

    Attributes:
        jacobian: `jacobian(t, y, args) -> (n, n)`: $\\partial f/\\partial y$ at least in its stiff part, in the
            coordinates of `ravel_pytree(y)` (for a fiber model: `model.stiff_jacobian`).
        rtol, atol: the step-size controller's tolerances (the Newton iteration is stopped relative to them).
        newton_tolerance: stop a stage's Newton iteration when its scaled update is below this (dimensionless).
        max_iterations: Newton iterations a stage may take before the step is rejected.
        force_rtol: relative tolerance of the elastic forces' local error, as the velocity $J e$ it drives against
            the RMS velocity (dimensionless; module docstring); `None`: sqrt(rtol)/2.
    """

    term_structure: ClassVar = dfx.ODETerm
    interpolation_cls: ClassVar = StiffHermite
    jacobian: Callable = eqx.field(static=True)
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    newton_tolerance: float = eqx.field(static=True, default=0.03)
    max_iterations: int = eqx.field(static=True, default=15)
    force_rtol: float | None = eqx.field(static=True, default=None)

    def order(self, terms):
        return 5

    def error_order(self, terms):
        return 5

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        h = t1 - t0
        hg = h * _GAMMA
        flat0, unravel = ravel_pytree(y0)
        cfg = _Config(self.rtol, self.atol, self.newton_tolerance, self.max_iterations, 1e-13, 40)

        dynamic, static = eqx.partition((terms, args), eqx.is_array)
        vf, jac = _flat_functions(self.jacobian, static, unravel)

        # the six implicit stages as one `lax.scan` (compiled once, not six times: a sixth of the compile time of
        # the step and of its derivatives); rows of the tableau padded with zeros to the seven stages
        k_first = ravel_pytree(solver_state)[0]
        ks = jnp.zeros((_STAGES, flat0.shape[0]), flat0.dtype).at[0].set(k_first)
        tableau = jax.tree.map(lambda v: jnp.asarray(v, flat0.dtype), (_A, _PREDICTOR, _C))

        def one_stage(carry, rows):
            ks, failed, _ = carry
            i, a, p, c = rows
            base = flat0 + h * (a @ ks)
            z, fail, j = _stage(vf, jac, cfg, base, flat0 + h * (p @ ks), hg, (t0 + c * h, dynamic), failed)
            return (ks.at[i].set((z - base) / hg), jnp.maximum(failed, fail), j), z

        rows = (jnp.arange(1, _STAGES), *tableau)
        n = flat0.shape[0]
        carry = (ks, jnp.zeros((), flat0.dtype), jnp.zeros((n, n), flat0.dtype))
        (ks, failed, jz), zs = jax.lax.scan(one_stage, carry, rows)
        z = zs[-1]
        # jz: the Jacobian at the last stage's last Newton iterate but one (its time is t1): the program evaluates
        # no further Jacobian for the error estimate
        e = h * (jnp.asarray(_TABLEAU.b_error, flat0.dtype) @ ks)
        err = lu_solve(_factor_matrix(jz, hg), e)
        # the error of the elastic forces: J e is the velocity the local error's elastic force drives (its stiff
        # part, the tension's error, is E* times a strain error far below rtol |y|); against force_rtol × the RMS
        # velocity. The controller sees the larger of the two scaled errors.
        force_rtol = 0.5 * self.rtol**0.5 if self.force_rtol is None else self.force_rtol
        force = _rms(jz @ e, force_rtol * jnp.sqrt(jnp.mean(ks[-1] ** 2)) + self.atol)
        state = _rms(err, self.atol + self.rtol * jnp.maximum(jnp.abs(flat0), jnp.abs(z)))
        err = err * jnp.maximum(1.0, force / jnp.maximum(state, jnp.finfo(z.dtype).tiny))
        err = jnp.where((failed > 0) | ~jnp.all(jnp.isfinite(z)), jnp.inf, err)
        y1, f1 = unravel(z), unravel(ks[-1])
        relax = _Relaxation(self.jacobian, dataclasses.replace(cfg, fallback_first=True), terms, args, hg)
        dense_info = dict(
            y0=y0,
            y1=y1,
            k0=jax.tree.map(lambda v: h * v, solver_state),
            k1=jax.tree.map(lambda v: h * v, f1),
            relax=relax,
        )
        return y1, unravel(err), dense_info, f1, dfx.RESULTS.successful
