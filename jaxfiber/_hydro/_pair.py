r"""Pair blocks of the grand mobility between two equal beads: as dense matrices and as mat-vecs.

Conventions (physics.md §2.1): $d = x_\alpha - x_\beta$ points from the source bead β to the target bead α;
generalized forces are those the beads exert on the fluid. A pair with $d = 0$ (a bead with itself, or two coincident
beads) gives exactly the self block, so self and pair terms need no separate code. The dense forms are written with the
index (tensor) expressions; the mat-vec forms with the vector expressions; the tests check that both agree.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._basis import basis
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
    """Dense 11×11 grand-mobility pair block; rows (U, Ω, −E), columns (F, T, S), E and S in the 5-basis."""
    dtype = d.dtype
    e, rho = _geometry(d, bead_radius)
    s = pair_scalars(rho)
    c1, c2, c3 = _prefactors(bead_radius, viscosity)
    eye = jnp.eye(3, dtype=dtype)
    ee = jnp.outer(e, e)
    eps = _levi_civita(dtype)
    Y = basis(dtype)
    ft = ft_block(d, bead_radius, viscosity)
    eee = jnp.einsum("i,j,k->ijk", e, e, e)
    # U_i ← S_jk
    g_u = c2 * (s.xg * eee + 2 * s.yg * (jnp.einsum("ij,k->ijk", eye, e) - eee))
    us = jnp.einsum("ijk,mjk->im", g_u, Y)
    # Ω_i ← S_jl : Ω = −2 y^h (S·e) × e
    h_o = -2 * c3 * s.yh * jnp.einsum("ijk,k,l->ijl", eps, e, e)
    os = jnp.einsum("ijl,mjl->im", h_o, Y)
    # (−E)_jk ← F_i
    g_e = -c2 * (
        (s.xg - 2 * s.yg) * jnp.einsum("i,jk->jki", e, ee - eye / 3)
        + s.yg
        * (
            jnp.einsum("ji,k->jki", eye, e)
            + jnp.einsum("j,ki->jki", e, eye)
            - (2.0 / 3.0) * jnp.einsum("i,jk->jki", e, eye)
        )
    )
    ef = jnp.einsum("mjk,jki->mi", Y, g_e)
    # (−E)_jl ← T_i : −y^h [(e×T) e + e (e×T)], (e×T)_j = eps_jai e_a T_i
    ex = jnp.einsum("jai,a->ji", eps, e)
    h_e = -c3 * s.yh * (jnp.einsum("ji,l->jli", ex, e) + jnp.einsum("j,li->jli", e, ex))
    et = jnp.einsum("mjl,jli->mi", Y, h_e)
    # (−E)_ij ← S_kl : x^m T0 + y^m T1 + z^m T2
    p = ee - eye / 3
    t0 = 1.5 * jnp.einsum("ij,kl->ijkl", p, p)
    d_ = eye
    t1 = 0.5 * (
        jnp.einsum("jl,i,k->ijkl", d_, e, e)
        + jnp.einsum("ik,j,l->ijkl", d_, e, e)
        + jnp.einsum("jk,i,l->ijkl", d_, e, e)
        + jnp.einsum("il,j,k->ijkl", d_, e, e)
        - 4 * jnp.einsum("i,j,k,l->ijkl", e, e, e, e)
    )
    t2 = 0.5 * (
        jnp.einsum("ik,jl->ijkl", d_, d_)
        + jnp.einsum("jk,il->ijkl", d_, d_)
        - jnp.einsum("ij,kl->ijkl", d_, d_)
        + jnp.einsum("kl,i,j->ijkl", d_, e, e)
        + jnp.einsum("ij,k,l->ijkl", d_, e, e)
        - jnp.einsum("jl,i,k->ijkl", d_, e, e)
        - jnp.einsum("ik,j,l->ijkl", d_, e, e)
        - jnp.einsum("jk,i,l->ijkl", d_, e, e)
        - jnp.einsum("il,j,k->ijkl", d_, e, e)
        + jnp.einsum("i,j,k,l->ijkl", e, e, e, e)
    )
    t = c3 * (s.xm * t0 + s.ym * t1 + s.zm * t2)
    es = jnp.einsum("mij,ijkl,nkl->mn", Y, t, Y)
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
