"""Dense SPD solves (`_hydro._linalg`): values, derivatives of every order, batching, and no batched LAPACK on CPU.

The reason for the module: jaxlib 0.10's batched CPU LAPACK kernels queue their chunks on XLA's intra-op pool and
block on them, so a program with as many independent batched factorisations as the pool has threads hangs. The
subprocess test reproduces that hang with plain `jnp.linalg` (recorded, not asserted: it is a race, and later
jaxlib releases compile the parallel path out) and asserts the same program built on `_linalg` finishes. The
structural tests assert that the compiled CPU programs of the library's vmapped paths contain no LAPACK call on a
batched operand, which is what rules the hang out whatever the scheduling.
"""

import os
import re
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.hydro import _linalg as la
from jaxfiber.hydro._levels import spd_solve as checked_spd_solve


def _spd(rng, n, batch=()):
    m = rng.normal(size=(*batch, n, n))
    return m @ np.swapaxes(m, -1, -2) + n * np.eye(n)


def _lapack_calls(compiled_text):
    """`(target, first operand shape)` of every LAPACK custom call in a compiled CPU HLO module."""
    calls = []
    for line in compiled_text.splitlines():
        target = re.search(r'custom_call_target="(lapack_\w+)"', line)
        if target:
            shape = re.search(r"operand_layout_constraints=\{\w+\[([\d,]*)\]", line)
            calls.append((target.group(1), tuple(int(s) for s in shape.group(1).split(",") if s)))
    return calls


def _assert_no_batched_lapack(fn, *args):
    calls = _lapack_calls(jax.jit(fn).lower(*args).compile().as_text())
    assert calls, "expected LAPACK calls in the program (the check would be empty otherwise)"
    batched = [(t, s) for t, s in calls if len(s) != 2]
    assert not batched, f"batched LAPACK calls (can deadlock jaxlib 0.10's CPU pool): {batched}"
    return calls


# --- values and derivatives -------------------------------------------------------------------------------------


@pytest.mark.parametrize("rhs_shape", [(7,), (7, 3)])
def test_solve_and_factor_match_numpy(rhs_shape):
    rng = np.random.default_rng(0)
    a, b = _spd(rng, 7), rng.normal(size=rhs_shape)
    np.testing.assert_allclose(la.spd_solve(a, b), np.linalg.solve(a, b), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(la.cholesky(a), np.linalg.cholesky(a), rtol=1e-13, atol=1e-14)
    lower = np.linalg.cholesky(a)
    np.testing.assert_allclose(la.triangular_solve(lower, b), np.linalg.solve(lower, b), rtol=1e-12)
    np.testing.assert_allclose(la.triangular_solve(lower, b, transpose=True), np.linalg.solve(lower.T, b), rtol=1e-12)


def test_not_positive_definite_gives_nan_and_the_checked_solve_says_so():
    a = np.diag([1.0, -1.0, 2.0])
    assert np.isnan(np.asarray(la.spd_solve(a, np.ones(3)))).any()
    with pytest.raises(Exception, match="not positive definite"):
        checked_spd_solve(jnp.asarray(a), jnp.ones(3), "Test matrix")


def _loss(fn):
    def loss(m, b):
        a = m @ m.T + m.shape[0] * jnp.eye(m.shape[0], dtype=m.dtype)
        return jnp.sum(jnp.sin(fn(a, b)))

    return loss


def _cholesky_loss(m):
    a = m @ m.T + m.shape[0] * jnp.eye(m.shape[0], dtype=m.dtype)
    return jnp.sum(jnp.cos(la.cholesky(a)) * jnp.arange(1.0, 1 + m.shape[0] ** 2).reshape(m.shape))


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(1)
    m, b = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
    loss = _loss(la.spd_solve)
    gm, gb = jax.grad(loss, (0, 1))(m, b)
    h = 1e-6
    for i, j in [(0, 0), (1, 3), (4, 2)]:
        e = np.zeros_like(m)
        e[i, j] = h
        fd = (loss(m + e, b) - loss(m - e, b)) / (2 * h)
        np.testing.assert_allclose(gm[i, j], fd, rtol=1e-7, atol=1e-9)
    for i, j in [(0, 0), (3, 1)]:
        e = np.zeros_like(b)
        e[i, j] = h
        np.testing.assert_allclose(gb[i, j], (loss(m, b + e) - loss(m, b - e)) / (2 * h), rtol=1e-7, atol=1e-9)
    gc = jax.grad(_cholesky_loss)(m)
    for i, j in [(0, 1), (2, 2), (4, 0)]:
        e = np.zeros_like(m)
        e[i, j] = h
        fd = (_cholesky_loss(m + e) - _cholesky_loss(m - e)) / (2 * h)
        np.testing.assert_allclose(gc[i, j], fd, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize(
    "derivative",
    [
        lambda f: jax.grad(f, (0, 1)),
        lambda f: jax.jacfwd(f, (0, 1)),
        lambda f: jax.hessian(f),
        lambda f: jax.jacrev(jax.jacfwd(f)),
    ],
    ids=["grad", "jacfwd", "hessian", "jacrev_of_jacfwd"],
)
def test_derivatives_of_every_order_equal_jax_linalg(derivative):
    rng = np.random.default_rng(2)
    m, b = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
    ours = derivative(_loss(la.spd_solve))(m, b)
    ref = derivative(_loss(jnp.linalg.solve))(m, b)
    for x, y in zip(jax.tree.leaves(ours), jax.tree.leaves(ref), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)
    ours_c = jax.hessian(_cholesky_loss)(m)
    ref_c = jax.hessian(
        lambda m: jnp.sum(jnp.cos(jnp.linalg.cholesky(m @ m.T + 5 * jnp.eye(5))) * jnp.arange(1.0, 26).reshape(5, 5))
    )(m)
    np.testing.assert_allclose(ours_c, ref_c, rtol=1e-9, atol=1e-11)


# --- batching -----------------------------------------------------------------------------------------------------


def test_vmap_paths_equal_a_loop_of_single_solves():
    rng = np.random.default_rng(3)
    a, b = _spd(rng, 6, (4,)), rng.normal(size=(4, 6, 2))
    loop = np.stack([np.linalg.solve(a[i], b[i]) for i in range(4)])
    np.testing.assert_allclose(jax.jit(jax.vmap(la.spd_solve))(a, b), loop, rtol=1e-12)
    # one matrix, a batch of right-hand sides (the single-factor path: columns of one solve)
    single = jax.jit(jax.vmap(la.spd_solve, in_axes=(None, 0)))(a[0], b)
    np.testing.assert_allclose(single, np.stack([np.linalg.solve(a[0], b[i]) for i in range(4)]), rtol=1e-12)
    # a batch of matrices against one right-hand side, and vmap of vmap
    one_rhs = jax.vmap(la.spd_solve, in_axes=(0, None))(a, b[0])
    np.testing.assert_allclose(one_rhs, np.stack([np.linalg.solve(a[i], b[0]) for i in range(4)]), rtol=1e-12)
    nested = jax.vmap(jax.vmap(la.spd_solve))(np.stack([a, a[::-1]]), np.stack([b, b]))
    np.testing.assert_allclose(nested[0], loop, rtol=1e-12)
    np.testing.assert_allclose(nested[1, 0], np.linalg.solve(a[3], b[0]), rtol=1e-12)
    # vmap of a gradient equals the gradients one by one
    m = rng.normal(size=(4, 6, 6))
    g = jax.jit(jax.vmap(jax.grad(_loss(la.spd_solve), (0, 1))))(m, b)
    g_ref = [jax.grad(_loss(jnp.linalg.solve), (0, 1))(m[i], b[i]) for i in range(4)]
    for k in range(2):
        np.testing.assert_allclose(g[k], np.stack([r[k] for r in g_ref]), rtol=1e-10, atol=1e-12)


def test_float32_stays_float32_under_vmap_and_grad():
    rng = np.random.default_rng(4)
    m, b = rng.normal(size=(3, 5, 5)).astype(np.float32), rng.normal(size=(3, 5)).astype(np.float32)
    z = jax.vmap(_loss(la.spd_solve))(m, b)
    g = jax.vmap(jax.grad(_loss(la.spd_solve)))(m, b)
    assert z.dtype == jnp.float32 and g.dtype == jnp.float32
    np.testing.assert_allclose(g, jax.vmap(jax.grad(_loss(jnp.linalg.solve)))(m, b), rtol=1e-3, atol=1e-4)


def test_cpu_programs_contain_no_batched_lapack_call():
    rng = np.random.default_rng(5)
    a, b = _spd(rng, 6, (4,)), rng.normal(size=(4, 6, 2))
    calls = _assert_no_batched_lapack(jax.vmap(la.spd_solve), a, b)
    assert {"lapack_dpotrf_ffi", "lapack_dtrsm_ffi"} <= {t for t, _ in calls}
    _assert_no_batched_lapack(jax.vmap(jax.grad(_loss(la.spd_solve))), rng.normal(size=(4, 6, 6)), b)
    _assert_no_batched_lapack(jax.vmap(jax.jacfwd(_loss(la.spd_solve))), rng.normal(size=(4, 6, 6)), b)
    # the premise of the check: plain jax emits batched calls for the same program
    plain = _lapack_calls(
        jax.jit(jax.vmap(lambda a, b: jax.scipy.linalg.cho_solve((jnp.linalg.cholesky(a), True), b)))
        .lower(a, b)
        .compile()
        .as_text()
    )
    assert any(len(s) == 3 for _, s in plain)


@pytest.mark.parametrize("level", ["ft", "fts"])
def test_vmapped_fiber_dynamics_and_rigid_response_have_no_batched_lapack_call(level):
    """The library paths that run under vmap: stresslet series of saved states (flexible dynamics with non-slip
    constraints, rigid direct response), sweeps (vmap of `simulate`)."""
    x = jf.straight_positions(6, 2.0)
    shear = jf.simple_shear(1.0)
    fiber, state = jf.flexible_fiber(
        x,
        bead_radius=1.0,
        viscosity=1.0,
        stretch_stiffness=100.0,
        bend_stiffness=10.0,
        twist_stiffness=10.0,
        flow=shear,
        hydrodynamics=level,
    )
    states = jax.tree.map(lambda v: jnp.stack([v, v * (1 + 1e-3)]), state)
    dyn = lambda s: (fiber.dynamics(s).velocities, fiber.dynamics(s).stresslets)
    _assert_no_batched_lapack(jax.vmap(dyn), states)
    rigid, rs = jf.rigid_fiber(x, bead_radius=1.0, viscosity=1.0, flow=shear, hydrodynamics=level, body_frame=False)
    _assert_no_batched_lapack(jax.vmap(lambda s: rigid.response(s)), jax.tree.map(lambda v: jnp.stack([v, v]), rs))
    ts = jnp.linspace(0.0, 0.5, 3)
    _assert_no_batched_lapack(jax.vmap(lambda s: jf.simulate(fiber, s, ts).ys.positions), states)
    # implicit integrators: their Newton iterations' LU (lineax) too
    implicit = jax.vmap(lambda s: jf.simulate(fiber, s, ts, solver="kvaerno5").ys.positions)
    calls = _assert_no_batched_lapack(implicit, states)
    assert "lapack_dgetrf_ffi" in {t for t, _ in calls}
    one_by_one = [
        jf.simulate(fiber, jax.tree.map(lambda v, i=i: v[i], states), ts, solver="kvaerno5") for i in range(2)
    ]
    np.testing.assert_allclose(
        jax.jit(implicit)(states), np.stack([np.asarray(o.ys.positions) for o in one_by_one]), rtol=1e-10, atol=1e-12
    )


def test_loop_batched_lu_matches_lineax_lu_and_scipy():
    import lineax as lx

    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(3, 6, 6)) + 6 * np.eye(6), rng.normal(size=(3, 6))
    for trans in (0, 1):
        ref = np.stack([np.linalg.solve(a[i].T if trans else a[i], b[i]) for i in range(3)])
        z = jax.vmap(lambda m, v, t=trans: la.lu_solve(la.lu_factor(m), v, trans=t))(a, b)
        np.testing.assert_allclose(z, ref, rtol=1e-12)
        single = jax.vmap(lambda v, t=trans: la.lu_solve(la.lu_factor(a[0]), v, trans=t))(b)
        np.testing.assert_allclose(single, np.linalg.solve(a[0].T if trans else a[0], b.T).T, rtol=1e-12)

    def solve(m, v, solver):
        return lx.linear_solve(lx.MatrixLinearOperator(m), v, solver).value

    ours = jax.vmap(lambda m, v: solve(m, v, la.LoopBatchedLU()))(a, b)
    np.testing.assert_allclose(ours, jax.vmap(lambda m, v: solve(m, v, lx.LU()))(a, b), rtol=1e-13)
    # lineax differentiates the solve itself (the factorisation is not differentiated): gradients agree
    g = jax.grad(lambda m: jnp.sum(jnp.sin(solve(m, b[0], la.LoopBatchedLU()))))(a[0])
    g_ref = jax.grad(lambda m: jnp.sum(jnp.sin(solve(m, b[0], lx.LU()))))(a[0])
    np.testing.assert_allclose(g, g_ref, rtol=1e-12)
    _assert_no_batched_lapack(jax.vmap(lambda m, v: solve(m, v, la.LoopBatchedLU())), a, b)


_CONCURRENT = """
import sys, jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
from jaxfiber.hydro import _linalg as la
which = sys.argv[1]
batch, k, n = 64, 4, 66
def spd(key):
    a = jax.random.normal(key, (batch, n, n))
    return a @ jnp.swapaxes(a, -1, -2) + n * jnp.eye(n)
mats = [spd(jax.random.PRNGKey(i)) for i in range(k)]
if which == "jaxfiber":
    solve = la.spd_solve
else:
    solve = lambda a, b: jax.scipy.linalg.cho_solve((jnp.linalg.cholesky(a), True), b)
# k independent batched solves in one program: the thunk executor may run them concurrently
f = jax.jit(lambda ms: [jax.vmap(solve)(m, m) for m in ms])
for i in range(100):
    jax.block_until_ready(f(mats))
    print(i + 1, flush=True)  # progress: on a timeout, tells a hang (no progress) from a slow, loaded machine
print("finished")
"""


def test_concurrent_batched_solves_finish(tmp_path):
    """Four independent vmapped solves in one jitted program, 100 times, in a fresh process (default threading)."""
    script = tmp_path / "batched_solves.py"
    script.write_text(textwrap.dedent(_CONCURRENT))
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "OPENBLAS_NUM_THREADS")}
    # ~5 s on idle cores; default threading under a load of 5-6 (other jobs on the 2 cores) made it > 300 s
    # without a hang, so the limit is generous and a timeout says how far it got
    try:
        ours = subprocess.run(
            [sys.executable, str(script), "jaxfiber"], capture_output=True, text=True, timeout=900, env=env
        )
    except subprocess.TimeoutExpired as e:
        done = (e.stdout.decode() if isinstance(e.stdout, bytes) else e.stdout or "").split()
        pytest.fail(f"batched solves did not finish in 900 s: {done[-1] if done else 0} of 100 programs ran")
    assert ours.returncode == 0 and "finished" in ours.stdout, ours.stderr[-2000:]
    try:  # for the record only: plain jax on jaxlib 0.10 hangs here (a race; later releases fixed it)
        plain = subprocess.run(
            [sys.executable, str(script), "plain"], capture_output=True, text=True, timeout=20, env=env
        )
        print(f"plain jnp.linalg: finished (rc {plain.returncode})")
    except subprocess.TimeoutExpired:
        print("plain jnp.linalg: hung for 20 s (the jaxlib batched-LAPACK pool deadlock)")
