"""The matrix-free FT and FTS products by matrix products (`hydro/_products.py`, issue 14) against the per-pair
products (`_assembly.ft_apply_all_pairwise`, `fts_apply_all_pairwise`, the former implementations) and the dense
`ft_matrix` @ v, `fts_matrix` @ v."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfiber.hydro import ft_matrix, fts_matrix
from jaxfiber.hydro._assembly import ft_apply_all, ft_apply_all_pairwise, fts_apply_all, fts_apply_all_pairwise
from jaxfiber.hydro._products import ft_chunk_size, ft_coefficients, fts_chunk_size, stresslet_coefficients

A, ETA = 1.3, 0.7  # not 1, so that a wrong power of the radius or the viscosity shows
# float64: the expansion's rounding error is ~eps (1 + 2L/r)² of a pair's own contribution (L: the chunk's
# radius about its centroid), measured ≤ 3e-14 on these small clouds and ≤ 1e-12 on the chain far from the origin.
RTOL64 = 1e-12
RTOL32 = 1e-4  # float32 against the float64 dense product (measured ≤ 1.5e-5, see the test)


def _cloud(n=23, seed=0):
    """Random beads in a box of side ~4a·n^(1/3): many overlapping pairs (r < 2a), plus two coincident pairs and one
    touching pair (r = 2a exactly)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 3.0 * A * n ** (1 / 3), size=(n, 3))
    x[5] = x[4]
    x[9] = x[4]
    x[12] = x[11] + np.array([2 * A, 0, 0])
    return x


def _chain_far(n=40):
    """Straight chain at spacing 2.2a, 1e3 a from the origin (the cancellation case)."""
    return 2.2 * A * np.arange(n)[:, None] * np.array([1.0, 0.3, -0.2]) / np.sqrt(1.13) + 1e3 * A


def _loads(n, seed=1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)), rng.normal(size=(n, 3))


def _dense(x, f, t):
    n = x.shape[0]
    y = np.asarray(ft_matrix(jnp.asarray(x), A, ETA)) @ np.concatenate([f.reshape(-1), t.reshape(-1)])
    return y[: 3 * n].reshape(n, 3), y[3 * n :].reshape(n, 3)


def _rel(got, want):
    got, want = np.concatenate([np.asarray(g) for g in got]), np.concatenate(want)
    return float(np.abs(got - want).max() / np.abs(want).max())


@pytest.mark.parametrize("shape", ["cloud", "chain_far"])
def test_against_pairwise_and_dense_float64(shape):
    """Several chunk sizes (None, 1, one not dividing N, N, more than N) in one program."""
    x = _cloud() if shape == "cloud" else _chain_far()
    n = x.shape[0]
    f, t = _loads(n)
    chunks = (None, 1, 7, n, 64)
    run = jax.jit(
        lambda x, f, t: (
            [ft_apply_all(x, f, t, A, ETA, c) for c in chunks] + [ft_apply_all_pairwise(x, f, t, A, ETA, None)]
        )
    )
    *outs, pairwise = run(jnp.asarray(x), jnp.asarray(f), jnp.asarray(t))
    dense = _dense(x, f, t)
    assert _rel(pairwise, dense) < RTOL64
    for c, out in zip(chunks, outs, strict=True):
        assert out[0].dtype == jnp.float64
        assert _rel(out, dense) < RTOL64, c
        assert _rel(out, [np.asarray(p) for p in pairwise]) < RTOL64, c


def test_float32_in_float32_out():
    """Measured against the float64 dense product: cloud 2e-7, chain 1e3 a out 1.5e-5 (its input rounding alone
    gives the per-pair product 1.7e-5); a 100-bead chain in one chunk 1e-4 (per-pair 1.2e-5)."""
    as32 = lambda a: jnp.asarray(a, jnp.float32)
    run = jax.jit(lambda x, f, t: [ft_apply_all(x, f, t, A, ETA, c) for c in (None, 6)])
    for x in (_cloud(), _chain_far()):
        f, t = _loads(x.shape[0])
        dense = _dense(x, f, t)
        for out in run(as32(x), as32(f), as32(t)):
            assert all(o.dtype == jnp.float32 for o in out)
            assert _rel(out, dense) < RTOL32


def test_self_and_coincident_exact():
    """d = 0 gives exactly the self mobility: one bead, and three beads at one point (each sees 3× the self term)."""
    f, t = _loads(3)
    c1 = 1 / (6 * np.pi * ETA * A)
    run = jax.jit(lambda x, f, t: ft_apply_all(x, f, t, A, ETA, None))
    u, w = run(jnp.ones((1, 3)), jnp.asarray(f[:1]), jnp.asarray(t[:1]))
    np.testing.assert_allclose(u, c1 * f[:1], rtol=1e-15)
    np.testing.assert_allclose(w, 0.75 * c1 / A**2 * t[:1], rtol=1e-15)
    u, w = run(jnp.full((3, 3), 2.5), jnp.asarray(f), jnp.asarray(t))
    np.testing.assert_allclose(u, np.broadcast_to(c1 * f.sum(0), (3, 3)), rtol=1e-14)
    np.testing.assert_allclose(w, np.broadcast_to(0.75 * c1 / A**2 * t.sum(0), (3, 3)), rtol=1e-14)


def _check_gradient(scalar, reference, x, h=1e-5):
    """`jax.grad(scalar)` at the flattened positions `x` against Richardson-extrapolated central differences
    2D(h) − D(2h) of `reference` (the same function, evaluated exactly per pair), all in one compiled program."""
    m = x.size
    steps = h * np.eye(m)
    x0 = jnp.asarray(x.reshape(-1))
    points = jnp.concatenate([x0 + steps, x0 - steps, x0 + 2 * steps, x0 - 2 * steps])
    run = jax.jit(lambda x0, points: (jax.grad(scalar)(x0), jax.vmap(reference)(points)))
    grad, values = run(x0, points)
    v = values.reshape(4, m)
    fd = 2 * (v[0] - v[1]) / (2 * h) - (v[2] - v[3]) / (4 * h)
    assert np.all(np.isfinite(grad))
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * float(np.abs(fd).max()))


def test_gradient_against_central_differences():
    """∂/∂x of a scalar of the product at overlapping, touching and coincident beads (one vmapped program).

    The differences are taken of the per-pair product (the same function): a step h = 1e-5 splits the coincident
    beads to r = h, where the expansion's rounding error ∝ 1/r (~1e-10 here) would swamp the difference quotient.
    At coincident beads the product is not smooth (terms in h|h|: B(r) T × d), so the central difference has an
    O(h) error there (measured 4e-6 relative); Richardson's 2D(h) − D(2h) removes it.
    """
    x = _cloud(n=13, seed=3)
    n = x.shape[0]
    f, t = _loads(n)
    wu, ww = _loads(n, seed=2)

    def scalar(xf, product):
        u, w = product(xf.reshape(n, 3), jnp.asarray(f), jnp.asarray(t), A, ETA, 5)
        return jnp.sum(u * wu) + jnp.sum(w * ww)

    _check_gradient(lambda xf: scalar(xf, ft_apply_all), lambda xf: scalar(xf, ft_apply_all_pairwise), x)


def test_vmap_over_position_sets():
    xs = np.stack([_cloud(n=14, seed=4), _cloud(n=14, seed=5)])
    f, t = _loads(14)
    batched = jax.jit(jax.vmap(lambda x: ft_apply_all(x, jnp.asarray(f), jnp.asarray(t), A, ETA, 4)))(jnp.asarray(xs))
    for k in range(2):
        assert _rel([batched[0][k], batched[1][k]], _dense(xs[k], f, t)) < RTOL64


def test_auto_chunk_size():
    assert [ft_chunk_size(n) for n in (1, 100, 128, 129, 2047, 2048, 4000)] == [1, 100, 128, 64, 64, 32, 32]


# --- FTS: (F, T, S) → (U, Ω, −E) -----------------------------------------------------------------------------------


def _chain_overlap(n=31):
    """A bent chain at spacing 1.1a (every neighbour pair overlaps, next neighbours at ~2.2a), 1e3 a from the
    origin."""
    k = np.arange(n)
    path = np.stack([k, 0.3 * np.sin(0.4 * k), 0.2 * np.cos(0.3 * k)], axis=1)
    path = path / np.linalg.norm(np.diff(path, axis=0), axis=1).mean()
    return 1.1 * A * path + 1e3 * A


def _fts_loads(n, seed=1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 5))


def _fts_dense(x, f, t, s):
    n = x.shape[0]
    y = np.asarray(fts_matrix(jnp.asarray(x), A, ETA)) @ np.concatenate([f.reshape(-1), t.reshape(-1), s.reshape(-1)])
    return y[: 3 * n].reshape(n, 3), y[3 * n : 6 * n].reshape(n, 3), y[6 * n :].reshape(n, 5)


def _fts_rel(got, want):
    got = np.concatenate([np.asarray(g).reshape(-1) for g in got])
    want = np.concatenate([np.asarray(w).reshape(-1) for w in want])
    return float(np.abs(got - want).max() / np.abs(want).max())


FTS_N = 23  # every FTS shape has 23 beads, so that each test's program compiles once for all shapes
_FTS_SHAPES = {"cloud": _cloud, "chain_far": lambda: _chain_far(FTS_N), "chain_overlap": lambda: _chain_overlap(FTS_N)}
_FTS_CHUNKS = (None, 7)  # all beads in one batch (None = N here), 7 (does not divide N); the batching: FT tests
_fts_run64 = jax.jit(
    lambda x, *v: [fts_apply_all(x, *v, A, ETA, c) for c in _FTS_CHUNKS] + [fts_apply_all_pairwise(x, *v, A, ETA, 5)]
)


@pytest.mark.parametrize("shape", list(_FTS_SHAPES))
def test_fts_against_pairwise_and_dense_float64(shape):
    """Each chunk size against the per-pair and the dense product (measured ≤ 1e-14); F, T and S also alone (one
    coupling block at a time, so that no sign error hides behind another block)."""
    x = _FTS_SHAPES[shape]()
    assert x.shape[0] == FTS_N and fts_chunk_size(FTS_N) == FTS_N
    loads = _fts_loads(FTS_N)
    alone = [[v if k == j else np.zeros_like(v) for k, v in enumerate(loads)] for j in range(3)]
    for case in [loads] + alone:
        *outs, pairwise = _fts_run64(jnp.asarray(x), *map(jnp.asarray, case))
        dense = _fts_dense(x, *case)
        assert _fts_rel(pairwise, dense) < RTOL64
        for c, out in zip(_FTS_CHUNKS, outs, strict=True):
            assert [o.shape for o in out] == [(FTS_N, 3), (FTS_N, 3), (FTS_N, 5)]
            assert all(o.dtype == jnp.float64 for o in out)
            assert _fts_rel(out, dense) < RTOL64, c
            assert _fts_rel(out, pairwise) < RTOL64, c


def test_fts_float32_in_float32_out():
    """Against the float64 dense product (measured: cloud ~3e-7, chain 1e3 a out ~2e-5, like the per-pair product
    with the same input rounding)."""
    as32 = lambda a: jnp.asarray(a, jnp.float32)
    run = jax.jit(lambda x, *v: fts_apply_all(x, *v, A, ETA, 6))
    for shape in ("cloud", "chain_far"):
        x = _FTS_SHAPES[shape]()
        loads = _fts_loads(FTS_N)
        out = run(as32(x), *map(as32, loads))
        assert all(o.dtype == jnp.float32 for o in out)
        assert _fts_rel(out, _fts_dense(x, *loads)) < RTOL32


def test_fts_self_and_coincident_exact():
    """d = 0 gives exactly the self terms (U = c₁F, Ω = ¾c₃T, −E = (9/10)c₃S, no cross coupling): one bead, and
    three beads at one point (each sees 3× the self term)."""
    f, t, s = _fts_loads(3)
    c1 = 1 / (6 * np.pi * ETA * A)
    c3 = c1 / A**2
    run = jax.jit(lambda x, *v: fts_apply_all(x, *v, A, ETA, None))
    u, w, e = run(jnp.ones((1, 3)), jnp.asarray(f[:1]), jnp.asarray(t[:1]), jnp.asarray(s[:1]))
    np.testing.assert_allclose(u, c1 * f[:1], rtol=1e-15)
    np.testing.assert_allclose(w, 0.75 * c3 * t[:1], rtol=1e-15)
    np.testing.assert_allclose(e, 0.9 * c3 * s[:1], rtol=1e-15)
    u, w, e = run(jnp.full((3, 3), 2.5), jnp.asarray(f), jnp.asarray(t), jnp.asarray(s))
    np.testing.assert_allclose(u, np.broadcast_to(c1 * f.sum(0), (3, 3)), rtol=1e-14)
    np.testing.assert_allclose(w, np.broadcast_to(0.75 * c3 * t.sum(0), (3, 3)), rtol=1e-14)
    np.testing.assert_allclose(e, np.broadcast_to(0.9 * c3 * s.sum(0), (3, 5)), rtol=1e-14)


def test_fts_gradient_against_central_differences():
    """∂/∂x of a scalar of the product at overlapping, touching and coincident beads, against Richardson-extrapolated
    central differences of the dense product (exact per pair, like the per-pair product of the FT test above; why
    Richardson: there). One batch of 13 beads (the backward pass through several batches compiles 1.5× longer)."""
    x = _cloud(n=13, seed=3)
    n = x.shape[0]
    loads = [jnp.asarray(v) for v in _fts_loads(n)]
    weights = [jnp.asarray(v) for v in _fts_loads(n, seed=2)]
    v_all, w_all = jnp.concatenate([v.reshape(-1) for v in loads]), jnp.concatenate([w.reshape(-1) for w in weights])

    def scalar(xf):
        out = fts_apply_all(xf.reshape(n, 3), *loads, A, ETA, None)
        return sum(jnp.sum(o * wt) for o, wt in zip(out, weights, strict=True))

    _check_gradient(scalar, lambda xf: w_all @ (fts_matrix(xf.reshape(n, 3), A, ETA) @ v_all), x)


def test_fts_coefficient_gradients_finite_float32():
    """float32, d/d(r²) of every coefficient at r = 0, at near-coincident beads and at either side of ρ = 2: the far
    forms see ρ ≥ 2 only, so their ρ⁻⁹ cannot overflow into a NaN gradient."""
    r2 = jnp.asarray([0.0, 1e-14, 1e-8, 1.0, 4 * A**2 * (1 - 1e-6), 4 * A**2, 9.0], jnp.float32)
    total = lambda r2: sum(jnp.sum(k) for k in ft_coefficients(r2, A, ETA) + stresslet_coefficients(r2, A, ETA))
    grad = jax.jit(jax.grad(total))(r2)
    assert grad.dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(grad)))


def test_fts_vmap_over_position_sets():
    xs = np.stack([_cloud(n=14, seed=4), _cloud(n=14, seed=5)])
    loads = _fts_loads(14)
    batched = jax.jit(jax.vmap(lambda x: fts_apply_all(x, *map(jnp.asarray, loads), A, ETA, 4)))(jnp.asarray(xs))
    for k in range(2):
        assert _fts_rel([o[k] for o in batched], _fts_dense(xs[k], *loads)) < RTOL64


def test_fts_auto_chunk_size():
    assert [fts_chunk_size(n) for n in (1, 100, 101, 1000, 4000)] == [1, 100, 32, 32, 32]
