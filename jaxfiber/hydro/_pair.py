r"""Pair blocks of the grand mobility between two equal beads: as dense matrices and as mat-vecs.

Conventions (docs/physics.md §2.1): $d = x_\alpha - x_\beta$ points from the source bead β to the target bead α;
generalized forces are those the beads exert on the fluid. A pair with $d = 0$ (a bead with itself, or two coincident
beads) gives exactly the self block, so self and pair terms need no separate code. The dense forms contract the tensor
expressions with the basis once per pair; the mat-vec forms apply the vector expressions to the bead's stresslet
tensor; the tests check both against each other and against an independent NumPy reference. `fts_fields` writes
the same entries out as elementwise expressions of r̂ and the scalars, for arrays of pairs (the dense assembly).
"""

from __future__ import annotations

import jax.numpy as jnp

from ._basis import BASIS, basis
from ._scalars import pair_scalars


def _geometry(d, bead_radius):
    """Unit vector and $\\rho = r/a$, safe (finite values and gradients) at $d = 0$."""
    r2 = jnp.sum(d * d)
    nonzero = r2 > 0
    r = jnp.sqrt(jnp.where(nonzero, r2, jnp.ones_like(r2)))
    e_x = jnp.zeros_like(d).at[0].set(1)
    rhat = jnp.where(nonzero, d / r, e_x)
    rho = jnp.where(nonzero, r, jnp.zeros_like(r)) / bead_radius
    return rhat, rho


def _levi_civita(dtype):
    eps = jnp.zeros((3, 3, 3), dtype)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps = eps.at[i, j, k].set(1).at[i, k, j].set(-1)
    return eps


def _prefactors(bead_radius, viscosity):
    c = 1 / (6 * jnp.pi * viscosity)
    return c / bead_radius, c / bead_radius**2, c / bead_radius**3


def ft_block(d, bead_radius, viscosity):
    """Dense 6×6 force–torque pair block `[[U←F, U←T], [Ω←F, Ω←T]]` for $d = x_\\alpha - x_\\beta$."""
    dtype = d.dtype
    e, rho = _geometry(d, bead_radius)
    s = pair_scalars(rho)
    c1, c2, c3 = _prefactors(bead_radius, viscosity)
    eye = jnp.eye(3, dtype=dtype)
    ee = jnp.outer(e, e)
    cross = jnp.einsum("ijk,k->ij", _levi_civita(dtype), e)  # cross @ v = v × e
    uf = c1 * (s.xa * ee + s.ya * (eye - ee))
    ut = -c2 * s.yb * cross
    of = -c2 * s.yb * cross
    ot = c3 * (s.xc * ee + s.yc * (eye - ee))
    return jnp.block([[uf, ut], [of, ot]])


def fts_block(d, bead_radius, viscosity):
    r"""Dense 11×11 grand-mobility pair block; rows (U, Ω, −E), columns (F, T, S), E and S in the 5-basis.

    With $a_m = \hat r\cdot Y_m\cdot\hat r$ and $b_m = Y_m\cdot\hat r$ the index forms of docs/physics.md §2.4
    contract to small products: $Y_m:T_0:Y_n = \tfrac32 a_m a_n$, $Y_m:T_1:Y_n = 2 b_m\cdot b_n - 2a_m a_n$,
    $Y_m:T_2:Y_n = \delta_{mn} + \tfrac12 a_m a_n - 2 b_m\cdot b_n$.
    """
    dtype = d.dtype
    e, rho = _geometry(d, bead_radius)
    s = pair_scalars(rho)
    c1, c2, c3 = _prefactors(bead_radius, viscosity)
    Y = basis(dtype)
    ft = ft_block(d, bead_radius, viscosity)
    b = Y @ e  # (5, 3): b_m = Y_m · e
    a = b @ e  # (5,):  a_m = e · Y_m · e
    aa = jnp.outer(a, a)
    bb = b @ b.T
    us = c2 * ((s.xg - 2 * s.yg) * jnp.outer(e, a) + 2 * s.yg * b.T)  # U_i ← s_m
    os = -2 * c3 * s.yh * jnp.cross(b, e).T  # Ω_i ← s_m
    ef = -c2 * ((s.xg - 2 * s.yg) * jnp.outer(a, e) + 2 * s.yg * b)  # (−E)_m ← F_i
    et = -2 * c3 * s.yh * jnp.cross(b, e)  # (−E)_m ← T_i
    es = c3 * (1.5 * s.xm * aa + s.ym * (2 * bb - 2 * aa) + s.zm * (jnp.eye(5, dtype=dtype) + 0.5 * aa - 2 * bb))
    return jnp.block([[ft, jnp.concatenate([us, os], axis=0)], [ef, et, es]])


def ft_apply(d, bead_radius, viscosity, force, torque):
    """Velocity and angular velocity of bead α caused by force and torque on bead β (vector forms)."""
    e, rho = _geometry(d, bead_radius)
    s = pair_scalars(rho)
    c1, c2, c3 = _prefactors(bead_radius, viscosity)
    fe = jnp.dot(e, force)
    te = jnp.dot(e, torque)
    u = c1 * (s.xa * fe * e + s.ya * (force - fe * e)) - c2 * s.yb * jnp.cross(torque, e)
    w = -c2 * s.yb * jnp.cross(force, e) + c3 * (s.xc * te * e + s.yc * (torque - te * e))
    return u, w


def fts_apply(d, bead_radius, viscosity, force, torque, stresslet5):
    """(U, Ω, −E in the 5-basis) of bead α caused by (F, T, S) on bead β (vector forms)."""
    dtype = d.dtype
    Y = basis(dtype)
    e, rho = _geometry(d, bead_radius)
    sc = pair_scalars(rho)
    c1, c2, c3 = _prefactors(bead_radius, viscosity)
    eye = jnp.eye(3, dtype=dtype)
    u, w = ft_apply(d, bead_radius, viscosity, force, torque)
    S = jnp.einsum("m,mij->ij", stresslet5, Y)
    wv = S @ e
    q = jnp.dot(e, wv)
    u = u + c2 * (sc.xg * q * e + 2 * sc.yg * (wv - q * e))
    w = w - 2 * c3 * sc.yh * jnp.cross(wv, e)
    fe = jnp.dot(e, force)
    ee = jnp.outer(e, e)
    minus_e = -c2 * (
        (sc.xg - 2 * sc.yg) * fe * (ee - eye / 3)
        + sc.yg * (jnp.outer(force, e) + jnp.outer(e, force) - (2.0 / 3.0) * fe * eye)
    )
    ext = jnp.cross(e, torque)
    minus_e = minus_e - c3 * sc.yh * (jnp.outer(ext, e) + jnp.outer(e, ext))
    rw = jnp.outer(e, wv)
    t0 = 1.5 * q * (ee - eye / 3)
    t1 = rw + rw.T - 2 * q * ee
    t2 = S + 0.5 * q * (eye + ee) - rw - rw.T
    minus_e = minus_e + c3 * (sc.xm * t0 + sc.ym * t1 + sc.zm * t2)
    return u, w, jnp.einsum("mij,ij->m", Y, minus_e)


# --- Component fields: every entry of the pair blocks as an elementwise expression of r̂ and the scalars ----------
#
# The dense assembly evaluates these on `(N, N)` arrays (one value per bead pair) and stacks them straight into the
# field-major bead order, so XLA writes each field block in one fused loop (see `_assembly.fts_blocks`).


def geometry_fields(dx, dy, dz, bead_radius):
    """`_geometry` for arrays of displacement components: unit-vector components `(ex, ey, ez)` and $\\rho$."""
    r2 = dx * dx + dy * dy + dz * dz
    nonzero = r2 > 0
    r = jnp.sqrt(jnp.where(nonzero, r2, jnp.ones_like(r2)))
    ex = jnp.where(nonzero, dx / r, jnp.ones_like(r))
    ey = jnp.where(nonzero, dy / r, jnp.zeros_like(r))
    ez = jnp.where(nonzero, dz / r, jnp.zeros_like(r))
    rho = jnp.where(nonzero, r, jnp.zeros_like(r)) / bead_radius
    return (ex, ey, ez), rho


def _basis_vectors(e, ee):
    """$b_m = Y_m\\cdot\\hat r$ (5 lists of 3 arrays) and $a_m = \\hat r\\cdot Y_m\\cdot\\hat r$ (5 arrays)."""
    b = [
        [_combine([(float(BASIS[m, i, j]), e[j]) for j in range(3) if BASIS[m, i, j] != 0], e[0]) for i in range(3)]
        for m in range(5)
    ]
    a = [
        _combine([(float(BASIS[m, i, j]), ee[i][j]) for i in range(3) for j in range(3) if BASIS[m, i, j] != 0], e[0])
        for m in range(5)
    ]
    return b, a


def _combine(terms, like):
    """Σ cᵢ·vᵢ over the nonzero coefficients; a zero array if there are none."""
    total = None
    for c, v in terms:
        term = v if c == 1.0 else c * v
        total = term if total is None else total + term
    return jnp.zeros_like(like) if total is None else total


def _cross(u, v):
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def fts_coefficients(rho, bead_radius, viscosity):
    """The per-pair coefficients of `fts_fields` (arrays shaped like `rho`), from the eleven scalar functions."""
    s = pair_scalars(rho)
    c1, c2, c3 = _prefactors(bead_radius, viscosity)
    return {
        "ka": c1 * (s.xa - s.ya),
        "da": c1 * s.ya,
        "kb": -c2 * s.yb,
        "kc": c3 * (s.xc - s.yc),
        "dc": c3 * s.yc,
        "g1": c2 * (s.xg - 2 * s.yg),
        "g2": 2 * c2 * s.yg,
        "h": -2 * c3 * s.yh,
        "p": c3 * s.zm,
        "q": c3 * (1.5 * s.xm - 2 * s.ym + 0.5 * s.zm),
        "t": c3 * (2 * s.ym - 2 * s.zm),
    }


def fts_fields(e, k, blocks=("uu", "us", "su", "ss")):
    r"""Entries of the grand-mobility pair block (rows (U, Ω, −E), columns (F, T, S)) as elementwise expressions.

    `e`: the unit-vector components (three arrays), `k`: `fts_coefficients` (arrays of the same shape). Returns
    `{name: rows}` for the requested field blocks `"uu"` (6×6), `"us"` (6×5), `"su"` (5×6), `"ss"` (5×5), each a
    list of rows of arrays (`None` for a structurally zero entry). The same expressions as `fts_block`, written out:
    $U\leftarrow F = k_a \hat r\hat r + d_a I$, $U\leftarrow T = \Omega\leftarrow F = k_b\,\varepsilon\cdot\hat r$,
    $U_i\leftarrow S_m = g_1 \hat r_i a_m + g_2 b_{m,i}$, $\Omega_i\leftarrow S_m = h\,(b_m\times\hat r)_i$,
    $(-E_m)\leftarrow S_n = p\,\delta_{mn} + q\, a_m a_n + t\, b_m\cdot b_n$; the (−E) ← (F, T) rows are
    $-(U\leftarrow S)^T$ and $(\Omega\leftarrow S)^T$ (symmetry, with $\hat r \to -\hat r$).
    """
    zero = None
    ee = [[e[i] * e[j] for j in range(3)] for i in range(3)]
    out = {}
    if "uu" in blocks:
        kb = k["kb"]
        # cross[i][j] = ε_ijk e_k, so cross @ v = v × e
        cross = [[zero, kb * e[2], -kb * e[1]], [-kb * e[2], zero, kb * e[0]], [kb * e[1], -kb * e[0], zero]]
        diag = lambda kk, dd, i, j: kk * ee[i][j] + dd if i == j else kk * ee[i][j]
        uf = [[diag(k["ka"], k["da"], i, j) for j in range(3)] for i in range(3)]
        ot = [[diag(k["kc"], k["dc"], i, j) for j in range(3)] for i in range(3)]
        out["uu"] = [uf[i] + cross[i] for i in range(3)] + [cross[i] + ot[i] for i in range(3)]
    if {"us", "su", "ss"} & set(blocks):
        b, a = _basis_vectors(e, ee)
    if {"us", "su"} & set(blocks):
        us = [[k["g1"] * e[i] * a[m] + k["g2"] * b[m][i] for m in range(5)] for i in range(3)]
        bxe = [_cross(b[m], e) for m in range(5)]
        os_ = [[k["h"] * bxe[m][i] for m in range(5)] for i in range(3)]
        if "us" in blocks:
            out["us"] = us + os_
        if "su" in blocks:
            out["su"] = [[-us[i][m] for i in range(3)] + [os_[i][m] for i in range(3)] for m in range(5)]
    if "ss" in blocks:
        bb = lambda m, n: b[m][0] * b[n][0] + b[m][1] * b[n][1] + b[m][2] * b[n][2]
        ss = [[k["q"] * a[m] * a[n] + k["t"] * bb(m, n) for n in range(5)] for m in range(5)]
        out["ss"] = [[ss[m][n] + k["p"] if m == n else ss[m][n] for n in range(5)] for m in range(5)]
    return out
