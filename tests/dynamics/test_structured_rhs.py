"""The flexible fiber's structured constraint solve against the dense formulation it replaced.

The reference here is independent of the library's structured code: the constraint Jacobian by forward mode of
each constraint's residual along every bead's translation and rotation (`jax.jacfwd`, dense `(m, 6N)`), the
level's dense effective mobility $M_{eff}$ (`linear_response`, its own Cholesky elimination of the stresslets), then
$\\lambda = -(J M_{eff} J^T)^{-1}(J u^{free} + \\kappa g)$ by `numpy.linalg.solve`. The structured paths (block
tridiagonal at free drain, gathered columns at FT, one bordered SPD system at FTS) must give the same velocities,
constraint forces and stresslets to round-off, with held ends and loads, free and in flow; and their derivatives
must match central differences.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.dynamics import flexible_fiber, hold_ends
from jaxfiber.energy import bead_loads
from jaxfiber.forces import BeadRows, rotated
from jaxfiber.geometry import FiberState, from_rotation_vector, multiply, normalize
from jaxfiber.geometry._shapes import straight_positions
from jaxfiber.hydro import from_five
from jaxfiber.hydro._banded import block_tridiagonal_solve

LEVELS = ("free_drain", "ft", "fts")
ENDS = {"free": {}, "clamped": {"first": "clamped"}, "pinned+tethered": {"first": "pinned", "last": "tethered"}}


def _model(n, level, ends="free", flow=True):
    model, rest = flexible_fiber(
        straight_positions(n, 2.0),
        bead_radius=1.0,
        viscosity=1.3,
        stretch_stiffness=40.0,
        bend_stiffness=10.0,
        twist_stiffness=8.0,
        hydrodynamics=level,
        flow=jf.simple_shear(0.7) if flow else None,
        loads=bead_loads([-1], n, force=[0.0, 0.3, 0.1], torque=[0.05, 0.0, 0.02]),
    )
    if ENDS[ends]:
        model = hold_ends(model, rest, **ENDS[ends])
    return model, rest


def _perturbed(rest, seed=0, size=0.1):
    rng = np.random.default_rng(seed)
    n = rest.positions.shape[0]
    x = rest.positions + size * rng.normal(size=(n, 3))
    turn = from_rotation_vector(jnp.asarray(size * rng.normal(size=(n, 3))))
    return FiberState(jnp.asarray(x), multiply(rest.orientations, turn))


def _dense_jacobian(constraint, x, q):
    """$\\partial g/\\partial(\\delta x, \\phi)$ `(m, 6N)` by forward mode, independent of `residual_and_rows`."""
    n = x.shape[0]

    def g(z):
        return constraint.residual(x + z[: 3 * n].reshape(n, 3), rotated(z[3 * n :].reshape(n, 3), q))

    return jax.jacfwd(g)(jnp.zeros(6 * n, x.dtype))


@eqx.filter_jit
def _dense_parts(model, state):
    """The dense reference's JAX parts in one compiled program (eager dispatch of each op is slow on CI)."""
    x, q = state.positions, normalize(state.orientations)
    n = x.shape[0]
    a, eta = model.bead_radius, model.viscosity
    flow = model._flow(x.dtype)
    d = model.dynamics(state)  # only its non-constraint forces are used (computed by jax.grad, not restructured)
    free = [k for k in d.forces if k not in ("non_slip", "ends")]
    f = jnp.concatenate([sum(d.forces[k] for k in free).reshape(-1), sum(d.torques[k] for k in free).reshape(-1)])
    response = model.hydrodynamics.linear_response(x, flow, a, eta)
    imposed = jnp.concatenate([flow.velocity(x).reshape(-1), jnp.tile(flow.angular_velocity, n)])
    present = [c for c in (model.non_slip, model.ends) if c is not None]
    jacs = [_dense_jacobian(c, x, q) for c in present]
    offsets = [c.relaxation_rate * c.residual(x, q) for c in present]
    einstein = model.hydrodynamics.bead_stresslets_without_unknowns(flow, n, a, eta, x.dtype)
    return d, f, response, response.velocities(f) + imposed, jacs, offsets, einstein


def _reference(model, state):
    """Velocities `(6N,)`, constraint forces by name `{name: (6N,)}` and stresslets, the dense way (numpy solve),
    and the model's own `dynamics` at `state`."""
    d, f, response, u, jacs, offsets, einstein = _dense_parts(model, state)
    n = state.positions.shape[0]
    m_eff, u, f = np.asarray(response.m_eff), np.asarray(u), np.asarray(f)
    names = [k for k, c in (("non_slip", model.non_slip), ("ends", model.ends)) if c is not None]
    jacs = [np.asarray(j) for j in jacs]
    jac, offset = np.concatenate(jacs), np.concatenate([np.asarray(o) for o in offsets])
    lam = -np.linalg.solve(jac @ m_eff @ jac.T, jac @ u + offset)
    by_name, start = {}, 0
    for name, j in zip(names, jacs, strict=True):
        by_name[name] = j.T @ lam[start : start + j.shape[0]]
        start += j.shape[0]
    fc = jac.T @ lam
    u = u + m_eff @ fc
    if response.s_map is None:
        stresslets = np.asarray(einstein)
    else:
        s = np.asarray(response.s_const) - np.asarray(response.s_map) @ (f + fc)
        stresslets = -np.asarray(from_five(jnp.asarray(s.reshape(n, 5))))
    return d, u, by_name, stresslets


def _close(actual, expected, tol=1e-12):
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(np.max(np.abs(expected)), 1e-300)
    assert np.max(np.abs(actual - expected)) <= tol * scale, np.max(np.abs(actual - expected)) / scale


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("ends", list(ENDS))
def test_structured_dynamics_equal_the_dense_formulation(level, ends):
    """Velocities, angular velocities, constraint forces and torques by name, hydrodynamic forces and stresslets
    equal the dense reference to 1e-12 relative (N = 9, loads, shear, random bent and twisted state)."""
    model, rest = _model(9, level, ends, flow=ends != "clamped")  # the clamped case in quiescent fluid
    state = _perturbed(rest)
    n = 9
    d, u, by_name, stresslets = _reference(model, state)
    _close(jnp.concatenate([d.velocities.reshape(-1), d.angular_velocities.reshape(-1)]), u)
    assert set(by_name) == {k for k in d.forces if k in ("non_slip", "ends")}
    for name, fc in by_name.items():
        _close(jnp.concatenate([d.forces[name].reshape(-1), d.torques[name].reshape(-1)]), fc)
    _close(d.stresslets, stresslets)
    total = sum(np.asarray(v) for v in d.forces.values())
    np.testing.assert_allclose(-np.asarray(d.hydrodynamic_forces), total, rtol=0, atol=1e-13 * np.abs(total).max())
    assert d.velocities.shape == (n, 3) and d.stresslets.shape == (n, 3, 3)


@pytest.mark.parametrize("level", LEVELS)
def test_constraint_rows_equal_forward_mode_jacobians(level):
    """`residual_and_rows` (per-bond and per-end blocks) scattered to dense equals `jax.jacfwd` of the residuals;
    `apply` and `transpose_apply` equal the dense products (1e-14)."""
    model, rest = _model(7, level, "pinned+tethered")
    state = _perturbed(rest, seed=3)
    n = 7
    v = jnp.asarray(np.random.default_rng(1).normal(size=(6 * n, 2)))
    m = jnp.asarray(np.random.default_rng(4).normal(size=(5, 6 * n)))

    @eqx.filter_jit
    def parts(c, x, q):
        q = normalize(q)
        g, rows = c.residual_and_rows(x, q)
        rows = rows if isinstance(rows, tuple) else (rows,)
        dense = jnp.concatenate([r.dense(n) for r in rows])
        lam = jnp.arange(1.0, 1.0 + dense.shape[0])
        return (
            (g, c.residual(x, q)),
            (dense, _dense_jacobian(c, x, q)),
            (jnp.concatenate([r.apply(v) for r in rows]), dense @ v),
            (jf.forces.stack_transpose_apply(rows, lam, n), dense.T @ lam),
            (jnp.concatenate([r.right_multiply(m) for r in rows], 1), m @ dense.T),
        )

    for c in (model.non_slip, model.ends):
        for actual, expected in parts(c, state.positions, state.orientations):
            np.testing.assert_allclose(actual, expected, atol=1e-14 * max(1.0, float(jnp.max(jnp.abs(expected)))))


def test_block_tridiagonal_solve_and_its_derivatives():
    """The block-tridiagonal solve equals a dense solve (1e-13); its forward and reverse derivatives in every
    argument equal central differences; a matrix that is not positive definite gives NaN."""
    rng = np.random.default_rng(0)
    p = 6
    band = np.zeros((2 * p, 2 * p + 2))
    for g in range(p):
        band[2 * g : 2 * g + 2, 2 * g : 2 * g + 4] = rng.normal(size=(2, 4))
    a = band @ band.T + 0.5 * np.eye(2 * p)
    diag = jnp.asarray(np.stack([a[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] for i in range(p)]))
    lower = jnp.asarray(np.stack([a[2 * i + 2 : 2 * i + 4, 2 * i : 2 * i + 2] for i in range(p - 1)]))
    rhs = jnp.asarray(rng.normal(size=(2 * p, 2)))
    np.testing.assert_allclose(block_tridiagonal_solve(diag, lower, rhs), np.linalg.solve(a, rhs), atol=1e-13)

    @jax.jit
    def loss(diag, lower, rhs):
        return jnp.sum(jnp.sin(block_tridiagonal_solve(diag, lower, rhs)))

    grads = jax.grad(loss, argnums=(0, 1, 2))(diag, lower, rhs)
    args = [diag, lower, rhs]
    for k, arg in enumerate(args):
        direction = jnp.asarray(rng.normal(size=arg.shape))
        h = 1e-6

        def shifted(s, k=k, direction=direction):
            return loss(*[v + s * direction if i == k else v for i, v in enumerate(args)])

        fd = (shifted(h) - shifted(-h)) / (2 * h)
        tangent = [jnp.zeros_like(v) if i != k else direction for i, v in enumerate(args)]
        np.testing.assert_allclose(jnp.sum(grads[k] * direction), fd, rtol=1e-7)
        np.testing.assert_allclose(jax.jvp(loss, tuple(args), tuple(tangent))[1], fd, rtol=1e-7)
    assert np.all(np.isnan(np.asarray(jax.jit(block_tridiagonal_solve)(-diag, lower, rhs))))


@pytest.mark.parametrize("level", LEVELS)
def test_vector_field_gradient_matches_finite_differences(level):
    """d/ds of a scalar of the vector field along a state direction and along the bend stiffness, by reverse and
    forward mode, equals central differences (relative 1e-6; clamped first end, loads, shear, N = 6)."""
    model, rest = _model(6, level, "clamped")
    state = _perturbed(rest, seed=5)
    rng = np.random.default_rng(6)
    dx = jnp.asarray(rng.normal(size=state.positions.shape))
    weights = jnp.asarray(rng.normal(size=(6, 7)))

    where = [e.name for e in model.energies].index("bend")
    kb = model.energies[where].stiffness

    def scalar(s, kb_scale):
        m = eqx.tree_at(lambda mm: mm.energies[where].stiffness, model, kb * kb_scale)
        y = m.vector_field(0.0, FiberState(state.positions + s * dx, state.orientations))
        return jnp.sum(jnp.concatenate([y.positions, y.orientations], 1) * weights)

    h = 1e-5

    @jax.jit
    def parts():  # reverse mode, forward mode and the four shifted evaluations: one compiled program
        grad = jax.grad(scalar, argnums=(0, 1))(0.0, 1.0)
        fwd = jax.jvp(scalar, (0.0, 1.0), (1.0, 0.0))[1]
        fd_s = (scalar(h, 1.0) - scalar(-h, 1.0)) / (2 * h)
        fd_k = (scalar(0.0, 1.0 + h) - scalar(0.0, 1.0 - h)) / (2 * h)
        return grad, fwd, fd_s, fd_k

    grad, fwd, fd_s, fd_k = parts()
    np.testing.assert_allclose(grad[0], fd_s, rtol=1e-6)
    np.testing.assert_allclose(fwd, fd_s, rtol=1e-6)
    np.testing.assert_allclose(grad[1], fd_k, rtol=1e-6)


@pytest.mark.parametrize("level", LEVELS)
def test_vector_field_vmaps_over_states(level):
    """A vmapped vector field over three states equals the single evaluations (1e-13)."""
    model, rest = _model(7, level, "pinned+tethered")
    states = [_perturbed(rest, seed=s, size=0.05) for s in range(3)]
    batch = jax.tree.map(lambda *v: jnp.stack(v), *states)
    vector_field = jax.jit(lambda y: model.vector_field(0.0, y))
    out = jax.jit(jax.vmap(lambda y: model.vector_field(0.0, y)))(batch)
    for i, s in enumerate(states):
        one = vector_field(s)
        _close(out.positions[i], one.positions, 1e-13)
        _close(out.orientations[i], one.orientations, 1e-13)


def test_bead_rows_layout():
    """`BeadRows` of one group on beads 2, 3 of 5 writes its blocks at translation columns 3·bead + c and rotation
    columns 3N + 3·bead + c."""
    blocks = jnp.arange(1.0, 1.0 + 2 * 2 * 2 * 3).reshape(1, 2, 2, 2, 3)
    dense = np.asarray(BeadRows(blocks, start=2).dense(5))
    assert dense.shape == (2, 30)
    np.testing.assert_array_equal(dense[:, 6:9], blocks[0, :, 0, 0])
    np.testing.assert_array_equal(dense[:, 9:12], blocks[0, :, 1, 0])
    np.testing.assert_array_equal(dense[:, 15 + 6 : 15 + 9], blocks[0, :, 0, 1])
    np.testing.assert_array_equal(dense[:, 15 + 9 : 15 + 12], blocks[0, :, 1, 1])
    assert np.count_nonzero(dense) == 24
