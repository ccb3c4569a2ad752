# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Loads and held ends: the cantilever and the clamped filament in flow against beam theory
#
# Two textbook checks of the bending model, with loads on chosen beads (`jaxfiber.energy.bead_loads`) and a clamped
# end (`jaxfiber.dynamics.hold_ends`, an exact constraint in the same Lagrange-multiplier solve as non-slip):
#
# 1. a **cantilever**: clamped at its first bead, a small transverse force $F$ on its last; its end deflection
#    converges to Euler–Bernoulli's $\delta = FL^3/(3B)$ at second order in $N$;
# 2. a **filament clamped in a flow**: standing across a weak simple shear, it bends under the drag of the level
#    of hydrodynamics; its static shape is the linear beam's under that drag.
#
# **Conventions.** Beads of radius $a = 1$ touch (bond $b = 2a$); lengths run from the clamped bead's centre, bead
# $j$ at $s_j = jb$, $L = (N-1)b$ (clamped centre to last centre), $B = k_b b$.
#
# At small load the static problem is linear and does not involve the fluid (at rest, the hydrodynamic force of
# a quiescent fluid vanishes): $K z + J^T\lambda = -f$, $Jz = 0$, with $K$ the elastic stiffness (the Jacobian of
# the model's `elastic_forces`), $J$ the constraint Jacobian (non-slip and the clamp), $z$ the 6N bead
# displacements and rotations, $f$ the load. One KKT solve per chain and a few chord iterations on the full
# residual (a transverse displacement stretches the bonds at second order). In the flow, the model's own
# `dynamics` at the answer confirms that it is at rest.

# %%
# float64 first: the deflections are 1e-4 of the length and the discretisation errors go down to 1e-5 of them.
# The library never changes JAX's configuration itself; this is the user's switch.
import jax

jax.config.update("jax_enable_x64", True)

import os  # noqa: E402

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxfiber as jf  # noqa: E402

jf.configure_cpu()  # one BLAS thread for the small dense solves: no stall on shared cores
from jaxfiber.dynamics import hold_ends  # noqa: E402
from jaxfiber.energy import bead_loads  # noqa: E402
from jaxfiber.geometry import FiberState, from_rotation_vector, multiply  # noqa: E402

A, BOND = 1.0, 2.0
KS, KB, KT = 80.0, 20.0, 20.0  # force/length, force·length (the PSM ratio k_s = 4 k_b / a²)
OUT = os.environ.get("JAXFIBER_STUDY_OUT", "study_output")  # where figures go (the tests point it elsewhere)
os.makedirs(OUT, exist_ok=True)


def clamped_chain(n, *, loads=None, flow=None, level="free_drain"):
    """`n` touching beads standing along +y from the origin, the first one clamped."""
    x = np.zeros((n, 3))
    x[:, 1] = BOND * np.arange(n)
    model, rest = jf.flexible_fiber(
        x,
        bead_radius=A,
        viscosity=1.0,
        stretch_stiffness=KS,
        bend_stiffness=KB,
        twist_stiffness=KT,
        hydrodynamics=level,
        flow=flow,
        loads=loads,
    )
    return hold_ends(model, rest, first="clamped"), rest


def displaced(state, z):
    """`state` moved by z = (bead displacements (3N), lab-frame rotation vectors (3N))."""
    n = state.positions.shape[0]
    turn = from_rotation_vector(z[3 * n :].reshape(n, 3))
    return FiberState(state.positions + z[: 3 * n].reshape(n, 3), multiply(turn, state.orientations))


@eqx.filter_jit
def static_state(model, state, load, iterations=6):
    """The static state under the generalized force `load` (6N: forces, then torques, held fixed) near `state`:
    the linear KKT solve, then chord iterations on the full residual (they remove the bond stretching that a
    transverse displacement causes at second order). Returns the state, the clamp's reaction force on the first
    bead (from the multipliers of its rows) and the largest remaining force imbalance (force)."""
    n = state.positions.shape[0]
    z0 = jnp.zeros(6 * n)
    stiffness = jax.jacfwd(lambda z: model.elastic_forces(displaced(state, z)))(z0)  # -K

    def rows(s):
        g_and_j = [c.residual_and_jacobian(s.positions, s.orientations) for c in (model.non_slip, model.ends)]
        return jnp.concatenate([gj[0] for gj in g_and_j]), jnp.concatenate([gj[1] for gj in g_and_j])

    jac = rows(state)[1]
    m = jac.shape[0]
    kkt = jnp.block([[stiffness, jac.T], [jac, jnp.zeros((m, m))]])

    def residual(zl):
        s = displaced(state, zl[: 6 * n])
        g, jac_s = rows(s)
        return jnp.concatenate([model.elastic_forces(s) + load + jac_s.T @ zl[6 * n :], g]), jac_s

    zl = jax.lax.fori_loop(
        0, iterations, lambda _, zl: zl - jnp.linalg.solve(kkt, residual(zl)[0]), jnp.zeros(6 * n + m)
    )
    r, jac_s = residual(zl)
    clamp = 6  # the clamp's rows come last (after the non-slip rows)
    reaction = (jac_s[-clamp:].T @ zl[-clamp:])[:3]  # J^T λ of the clamp's rows, on bead 0
    return displaced(state, zl[: 6 * n]), reaction, jnp.max(jnp.abs(r))


# %% [markdown]
# ## 1. The cantilever against $\delta = FL^3/(3B)$
#
# The tip force is set so that $\delta/L = 10^{-4}$. The discrete chain's bending springs sit at the bond
# midpoints; its exact deflection is $F b^2 (M^3/3 - M/12)/k_b$ for $M = N - 1$ bonds, i.e. Euler–Bernoulli times
# $1 - 1/(4M^2)$: the relative error falls at second order.

# %%
sizes = (10, 20, 40, 80)
errors, chains = [], {}
for n in sizes:
    length = (n - 1) * BOND
    force = 3 * KB * BOND * 1e-4 / length**2
    loads = bead_loads([-1], n, force=[force, 0.0, 0.0])  # on the last bead, along x
    model, rest = clamped_chain(n, loads=loads)
    x = rest.positions
    load = jnp.concatenate([-jax.grad(loads.energy)(x), loads.bead_torques(x)]).reshape(-1)  # 6N: forces, torques
    # the statics needs only the elastic chain and its constraints: the same compiled program serves every
    # load (and, below, the filament in flow) on a chain of this size
    chains[n] = clamped_chain(n)
    state, reaction, imbalance = static_state(chains[n][0], rest, load)
    delta = float(state.positions[-1, 0])
    errors.append(delta / (force * length**3 / (3 * KB * BOND)) - 1)
    print(
        f"N = {n:3d}: δ/δ_EB - 1 = {errors[-1]: .3e}   discrete theory -1/(4M²) = {-1 / (4 * (n - 1) ** 2): .3e}   "
        f"clamp reaction {float(reaction[0]) / force: .6f} F   imbalance {float(imbalance) / force:.1e} F"
    )
d = eqx.filter_jit(model.dynamics)(state)  # the loaded model's own dynamics at the last static state
speed, scale = float(jnp.max(jnp.abs(d.velocities))), force / (6 * np.pi * A)
reaction = float(d.forces["ends"][0, 0]) / force
print(f"N = {sizes[-1]}: largest bead speed there {speed:.1e} (F/6πηa = {scale:.1e}); forces/ends {reaction:.6f} F")
rates = np.log(np.asarray(errors[:-1]) / np.asarray(errors[1:])) / np.log(
    (np.asarray(sizes[1:]) - 1) / (np.asarray(sizes[:-1]) - 1)
)
print("observed order between successive N:", np.round(rates, 3))

# %% [markdown]
# The imbalance is the largest generalized force left unbalanced at the static state, round-off of the bond springs
# ($k_s\,\epsilon\,L$) against a load that shrinks as $1/L^2$; the clamp's reaction, the multipliers' share on the
# clamped bead, is $-F$, and the loaded model's `dynamics` (which knows nothing of this solve) agrees: at rest,
# with the same reaction in `forces/ends`.
#
# ## 2. A filament clamped in simple shear
#
# Clamped at the origin and standing along $+y$ in $u = \dot\gamma y e_x$, the filament feels, at rest, the drag
# of the flow on beads held still. At free drain that is each bead's Stokes drag, $6\pi\eta a\,\dot\gamma s_j$
# along $x$ and the torque $8\pi\eta a^3\Omega^\infty = -4\pi\eta a^3\dot\gamma$ about $z$. At FTS it comes from the
# grand mobility: the forces and torques that make every bead of the straight filament stand still
# (`jf.solve_mobility`), smaller in total (the beads shield each other). The linear beam under point forces $F_j$
# and couples $C_j$ at the beads: $B u'' = \sum_{s_j > s}[(s_j - s)F_j - C_j]$, $u(0) = u'(0) = 0$.

# %%
N_FLOW = 10  # a size of the cantilever study: its compiled static solve is reused
SHEAR = 1e-7  # 1/time: a tip deflection of a few 1e-4 L
s = BOND * np.arange(N_FLOW)
x_straight = np.stack([np.zeros(N_FLOW), s, np.zeros(N_FLOW)], axis=1)


def held_still_drag(level):
    """The fluid's force and torque (6N: forces then torques) on the straight filament held at rest."""

    def motion(ft):
        r = jf.solve_mobility(
            x_straight,
            forces=ft[: 3 * N_FLOW].reshape(N_FLOW, 3),
            torques=ft[3 * N_FLOW :].reshape(N_FLOW, 3),
            bead_radius=A,
            viscosity=1.0,
            velocity_gradient=jf.simple_shear(SHEAR),
            hydrodynamics=level,
        )
        return jnp.concatenate([r.velocities.reshape(-1), r.angular_velocities.reshape(-1)])

    zero = jnp.zeros(6 * N_FLOW)
    return jnp.linalg.solve(jax.jacfwd(motion)(zero), motion(zero))  # minus what holds the beads still


def beam(force, couple):
    """Deflection along x at the beads of the linear cantilever under point forces (x) and couples (z)."""
    u = np.zeros_like(s)
    for sj, f, c in zip(s[1:], force[1:], couple[1:], strict=True):  # bead 0's load goes into the clamp
        g_force = np.where(s <= sj, s**2 * (3 * sj - s) / 6, sj**2 * (3 * s - sj) / 6)
        g_couple = np.where(s <= sj, s**2 / 2, sj * (2 * s - sj) / 2)
        u += (f * g_force - c * g_couple) / (KB * BOND)
    return u


shapes = {}
for level in ("free_drain", "fts"):
    drag = held_still_drag(level)
    model, rest = clamped_chain(N_FLOW, flow=jf.simple_shear(SHEAR), level=level)
    state, _, _ = static_state(chains[N_FLOW][0], rest, drag)
    d = eqx.filter_jit(model.dynamics)(state)
    force, couple = np.asarray(drag[: 3 * N_FLOW : 3]), np.asarray(drag[3 * N_FLOW :].reshape(N_FLOW, 3)[:, 2])
    chain, theory = np.asarray(state.positions[:, 0]), beam(force, couple)
    shapes[level] = (chain, theory, force)
    residual = float(jnp.max(jnp.abs(d.velocities))) / (SHEAR * s[-1])
    print(
        f"{level:>10}: tip {chain[-1]:.4e} (beam {theory[-1]:.4e}, {chain[-1] / theory[-1] - 1:+.2e}); "
        f"max |chain - beam| / tip = {np.max(np.abs(chain - theory)) / theory[-1]:.1e}; "
        f"total drag {force.sum():.3e}; model's bead speeds at rest / γ̇L = {residual:.1e}"
    )
print("free drain drag is 6πηaγ̇s_j:", np.allclose(shapes["free_drain"][2], 6 * np.pi * SHEAR * s, rtol=1e-12))

# %% [markdown]
# The chain matches the beam within about $0.3/M^2$ of the tip deflection at both levels (the discretisation error
# of the cantilever, $1/(4M^2)$, in size), and the model's own dynamics is at rest there: the drag from
# `solve_mobility` and the drag in the model's multiplier solve are the same. At FTS the beads' remaining speed is
# $O(\delta/L)$ of $\dot\gamma L$: the drag used is the straight filament's, while the filament is deflected by a few
# $10^{-4}L$. `tests/dynamics/test_clamped_flow.py` checks this with the
# nonlinear static solve, the second-order convergence, the clamp's reaction, and a load 2·10⁴ times larger, which
# bends the filament far over downstream while the clamp holds to 1e-10.

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
m = np.asarray(sizes) - 1.0
ax1.loglog(sizes, np.abs(errors), "o", label="chain: |δ/δ_EB − 1|")
ax1.loglog(sizes, 1 / (4 * m**2), "-", color="0.5", label="1/(4M²): second order")
ax1.set(xlabel="beads N", ylabel="relative error of the end deflection", title="cantilever vs Euler–Bernoulli")
ax1.legend(fontsize=8)
for level, color in (("free_drain", "C0"), ("fts", "C3")):
    chain, theory, _ = shapes[level]
    ax2.plot(s / s[-1], theory / s[-1], "-", color=color, label=f"beam, {level} drag")
    ax2.plot(s / s[-1], chain / s[-1], "o", color=color, ms=4, label=f"chain, {level}")
ax2.set(xlabel="s / L", ylabel="deflection u_x / L", title=f"clamped in shear, N = {N_FLOW}, γ̇ = {SHEAR:g}")
ax2.legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(OUT, "loads_and_ends.png"), dpi=100)

# %% [markdown]
# The bundled scenes run the same set-ups in time: `jaxfiber run cantilever`, `jaxfiber run clamped_flow` (FTS),
# `jaxfiber run tethered_rigid`; their files hold the clamp's reaction as `forces/ends`, `torques/ends`.
