r"""Slow, independent NumPy reference for the jaxfiber hydrodynamics (test oracle).

Everything here is written from the formulas of ``docs/physics.md`` (sections 0, 1.3,
2.1-2.5, 3.1, 3.6) with plain double loops over bead pairs, for clarity rather than speed. It must
not import ``jaxfiber``: it exists to check that package independently.

Conventions (docs/physics.md §2.1-§2.2):

* Beads of equal radius ``a`` in a fluid of viscosity ``eta``; positions ``x`` of shape ``(N, 3)``.
* Pair separation ``r = x_alpha - x_beta`` (from source ``beta`` to target ``alpha``),
  ``rho = |r| / a``.
* Ambient linear flow ``U_inf(x) = L @ x`` with velocity gradient ``L[i, j] = du_i/dx_j``;
  ``E = (L + L^T)/2`` and ``Omega_i = -1/2 eps_ijk L_jk``.
* Generalised forces ``F, T, S`` are exerted *by the beads on the fluid*; hydrodynamic forces on
  the beads are ``F^H = -F``, ``T^H = -T``, ``S^H = -S``.
* Symmetric traceless tensors are stored as 5-vectors in the orthonormal GRPY basis ``Y_1..Y_5``:
  ``s_m = Y_m : S`` and ``S = sum_m s_m Y_m``.
* Layout of the ``11N`` grand mobility (fixed, bead-major inside each group)::

      rows    [U - U_inf (3N) ; Omega - Omega_inf (3N) ; -E_inf as 5-vectors (5N)]
      columns [F (3N)         ; T (3N)                 ; S as 5-vectors (5N)]

  so entry ``[3*i + p, 3*j + q]`` couples bead ``i`` velocity component ``p`` to bead ``j`` force
  component ``q``; the rotational group starts at ``3N`` and the strain group at ``6N``
  (5 entries per bead).
"""

import numpy as np

# --------------------------------------------------------------------------------------------------
# Symmetric traceless tensors: orthonormal GRPY basis (docs/physics.md §2.2)
# --------------------------------------------------------------------------------------------------


def _grpy_basis() -> np.ndarray:
    """Return the GRPY basis ``Y_1..Y_5`` as an array of shape ``(5, 3, 3)``."""
    ex, ey, ez = np.eye(3)
    s2, s6 = np.sqrt(2.0), np.sqrt(6.0)
    y1 = (np.outer(ex, ey) + np.outer(ey, ex)) / s2
    y2 = -(np.outer(ey, ez) + np.outer(ez, ey)) / s2
    y3 = (2.0 * np.outer(ez, ez) - np.outer(ex, ex) - np.outer(ey, ey)) / s6
    y4 = -(np.outer(ex, ez) + np.outer(ez, ex)) / s2
    y5 = (np.outer(ex, ex) - np.outer(ey, ey)) / s2
    return np.array([y1, y2, y3, y4, y5])


GRPY_BASIS = _grpy_basis()
"""Orthonormal basis of symmetric traceless 3x3 tensors, shape ``(5, 3, 3)``; ``Y_m:Y_n = d_mn``."""


def tensor_to_vec5(tensor) -> np.ndarray:
    """Components ``s_m = Y_m : A`` of a 3x3 tensor (only its symmetric traceless part survives)."""
    return np.einsum("mij,ij->m", GRPY_BASIS, np.asarray(tensor, dtype=float))


def vec5_to_tensor(vec) -> np.ndarray:
    """Symmetric traceless 3x3 tensor ``sum_m s_m Y_m`` from its 5 GRPY components."""
    return np.einsum("m,mij->ij", np.asarray(vec, dtype=float), GRPY_BASIS)


# --------------------------------------------------------------------------------------------------
# Scalar mobility functions (DBB normalisation), docs/physics.md §2.4 table
# --------------------------------------------------------------------------------------------------

SCALAR_NAMES = ("xa", "ya", "yb", "xc", "yc", "xg", "yg", "yh", "xm", "ym", "zm")


def far_scalars(rho: float) -> dict:
    """Far branch (Rotne-Prager + Faxén, DBB 1987) of the 11 scalars, used for ``rho >= 2``."""
    r = float(rho)
    return {
        "xa": 3.0 / (2.0 * r) - 1.0 / r**3,
        "ya": 3.0 / (4.0 * r) + 1.0 / (2.0 * r**3),
        "yb": -3.0 / (4.0 * r**2),
        "xc": 3.0 / (4.0 * r**3),
        "yc": -3.0 / (8.0 * r**3),
        "xg": 9.0 / (4.0 * r**2) - 18.0 / (5.0 * r**4),
        "yg": 6.0 / (5.0 * r**4),
        "yh": -9.0 / (8.0 * r**3),
        "xm": -9.0 / (2.0 * r**3) + 54.0 / (5.0 * r**5),
        "ym": 9.0 / (4.0 * r**3) - 36.0 / (5.0 * r**5),
        "zm": 9.0 / (5.0 * r**5),
    }


def overlap_scalars(rho: float) -> dict:
    """Overlap branch (generalised RPY, equal radii) of the 11 scalars, used for ``rho < 2``.

    At ``rho = 0`` it reduces to the self values ``xa = ya = 1``, ``yb = 0``, ``xc = yc = 3/4``,
    ``xg = yg = yh = 0``, ``xm = ym = zm = 9/10``.
    """
    r = float(rho)
    return {
        "xa": 1.0 - 3.0 * r / 16.0,
        "ya": 1.0 - 9.0 * r / 32.0,
        "yb": -3.0 * r / 8.0 + 9.0 * r**2 / 64.0,
        "xc": 3.0 / 4.0 - 27.0 * r / 64.0 + 3.0 * r**3 / 128.0,
        "yc": 3.0 / 4.0 - 81.0 * r / 128.0 + 15.0 * r**3 / 256.0,
        "xg": 9.0 * r / 20.0 - 9.0 * r**2 / 64.0,
        "yg": 9.0 * r / 40.0 - 3.0 * r**2 / 32.0,
        "yh": -27.0 * r / 128.0 + 9.0 * r**3 / 256.0,
        "xm": 9.0 / 10.0 - 27.0 * r / 32.0 + 9.0 * r**3 / 128.0,
        "ym": 9.0 / 10.0 - 45.0 * r / 64.0 + 9.0 * r**3 / 128.0,
        "zm": 9.0 / 10.0 - 9.0 * r / 16.0 + 9.0 * r**3 / 256.0,
    }


def scalar_functions(rho: float) -> dict:
    """DBB-normalised pair scalars at ``rho = r/a`` (far branch if ``rho >= 2``, else overlap).

    Args:
        rho: centre distance over bead radius, scalar ``>= 0``.

    Returns:
        dict with keys ``xa, ya, yb, xc, yc, xg, yg, yh, xm, ym, zm`` (floats).
    """
    return far_scalars(rho) if rho >= 2.0 else overlap_scalars(rho)


# --------------------------------------------------------------------------------------------------
# Pair responses: the explicit vector forms of docs/physics.md §2.4
# --------------------------------------------------------------------------------------------------


def pair_response(e, sc, a, eta, force, torque, stresslet):
    """Velocity, angular velocity and minus strain rate at bead alpha due to bead beta != alpha.

    Args:
        e: unit vector ``(x_alpha - x_beta) / r``, shape ``(3,)``.
        sc: the 11 scalars at this separation (see :func:`scalar_functions`).
        a: bead radius.
        eta: viscosity.
        force: force ``F_beta`` on the fluid, shape ``(3,)``.
        torque: torque ``T_beta`` on the fluid, shape ``(3,)``.
        stresslet: stresslet ``S_beta`` on the fluid, symmetric traceless ``(3, 3)``.

    Returns:
        ``(U, Omega, minus_E)`` contributed by beta at alpha, shapes ``(3,)``, ``(3,)``, ``(3, 3)``.
    """
    F = np.asarray(force, dtype=float)
    T = np.asarray(torque, dtype=float)
    S = np.asarray(stresslet, dtype=float)
    eye = np.eye(3)
    ee = np.outer(e, e)
    c = 1.0 / (6.0 * np.pi * eta)

    eF = e @ F
    eT = e @ T
    q = e @ S @ e  # r̂·S·r̂
    w = S @ e  # S·r̂

    # Translational velocity from F, T, S.
    u = c / a * (sc["xa"] * eF * e + sc["ya"] * (F - eF * e))
    u += -c / a**2 * sc["yb"] * np.cross(T, e)
    u += c / a**2 * (sc["xg"] * q * e + 2.0 * sc["yg"] * (w - q * e))

    # Angular velocity from F, T, S.
    om = -c / a**2 * sc["yb"] * np.cross(F, e)
    om += c / a**3 * (sc["xc"] * eT * e + sc["yc"] * (T - eT * e))
    om += -2.0 * c / a**3 * sc["yh"] * np.cross(w, e)

    # Minus strain rate from F, T, S.
    g_long = (sc["xg"] - 2.0 * sc["yg"]) * eF * (ee - eye / 3.0)
    g_trans = sc["yg"] * (np.outer(F, e) + np.outer(e, F) - 2.0 / 3.0 * eF * eye)
    minus_e = -c / a**2 * (g_long + g_trans)
    exT = np.cross(e, T)
    minus_e += -c / a**3 * sc["yh"] * (np.outer(exT, e) + np.outer(e, exT))
    t0 = 1.5 * q * (ee - eye / 3.0)
    t1 = np.outer(e, w) + np.outer(w, e) - 2.0 * q * ee
    t2 = S + 0.5 * q * (eye + ee) - np.outer(e, w) - np.outer(w, e)
    minus_e += c / a**3 * (sc["xm"] * t0 + sc["ym"] * t1 + sc["zm"] * t2)
    return u, om, minus_e


def self_response(a, eta, force, torque, stresslet):
    """Self terms (docs/physics.md §2.3): ``F/(6πηa)``, ``T/(8πηa³)``, ``3 S/(20πηa³)``."""
    u = np.asarray(force, dtype=float) / (6.0 * np.pi * eta * a)
    om = np.asarray(torque, dtype=float) / (8.0 * np.pi * eta * a**3)
    minus_e = 3.0 * np.asarray(stresslet, dtype=float) / (20.0 * np.pi * eta * a**3)
    return u, om, minus_e


def _block_11(response) -> np.ndarray:
    """Assemble the 11x11 block ``[U; Omega; -E(5)] <- [F; T; S(5)]`` column by column."""
    block = np.zeros((11, 11))
    zero3 = np.zeros(3)
    zero33 = np.zeros((3, 3))
    inputs = []
    for j in range(3):
        inputs.append((np.eye(3)[j], zero3, zero33))
    for j in range(3):
        inputs.append((zero3, np.eye(3)[j], zero33))
    for m in range(5):
        inputs.append((zero3, zero3, GRPY_BASIS[m]))
    for col, (f, t, s) in enumerate(inputs):
        u, om, minus_e = response(f, t, s)
        block[0:3, col] = u
        block[3:6, col] = om
        block[6:11, col] = tensor_to_vec5(minus_e)
    return block


def pair_block(x_alpha, x_beta, a, eta) -> np.ndarray:
    """11x11 mobility block coupling bead beta (source) to bead alpha (target), alpha != beta.

    Coincident distinct beads (``r = 0``) use the overlap branch at ``rho = 0`` with an arbitrary
    unit ``r̂`` (``e_x``), which reproduces the self block.
    """
    r = np.asarray(x_alpha, dtype=float) - np.asarray(x_beta, dtype=float)
    dist = np.linalg.norm(r)
    e = r / dist if dist > 0.0 else np.array([1.0, 0.0, 0.0])
    sc = scalar_functions(dist / a)
    return _block_11(lambda f, t, s: pair_response(e, sc, a, eta, f, t, s))


def self_block(a, eta) -> np.ndarray:
    """11x11 self block ``diag(I/(6πηa), I/(8πηa³), 3 I5/(20πηa³))``."""
    return _block_11(lambda f, t, s: self_response(a, eta, f, t, s))


# --------------------------------------------------------------------------------------------------
# Mobility matrices
# --------------------------------------------------------------------------------------------------


def _index_maps(n):
    """Index arrays ``(N, 11)`` placing bead ``i``'s generalised components in the 11N layout."""
    idx = np.zeros((n, 11), dtype=int)
    for i in range(n):
        idx[i, 0:3] = 3 * i + np.arange(3)
        idx[i, 3:6] = 3 * n + 3 * i + np.arange(3)
        idx[i, 6:11] = 6 * n + 5 * i + np.arange(5)
    return idx


def grand_mobility(x, a, eta) -> np.ndarray:
    """Full FTS grand mobility (RPY + GRPY overlap), shape ``(11N, 11N)``, layout: module doc.

    Args:
        x: bead positions, shape ``(N, 3)``.
        a: bead radius.
        eta: viscosity.

    Returns:
        Symmetric positive definite matrix mapping ``[F; T; S]`` to
        ``[U - U_inf; Omega - Omega_inf; -E_inf]``.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    idx = _index_maps(n)
    m = np.zeros((11 * n, 11 * n))
    diag = self_block(a, eta)
    for alpha in range(n):
        for beta in range(n):
            block = diag if alpha == beta else pair_block(x[alpha], x[beta], a, eta)
            m[np.ix_(idx[alpha], idx[beta])] = block
    return m


def mobility_ft(x, a, eta) -> np.ndarray:
    """Force-torque mobility: the ``(6N, 6N)`` U/Omega part of :func:`grand_mobility`."""
    n = np.asarray(x).shape[0]
    return grand_mobility(x, a, eta)[: 6 * n, : 6 * n]


def mobility_free_drain(x, a, eta) -> np.ndarray:
    """Free-draining mobility ``diag(I/(6πηa) (3N), I/(8πηa³) (3N))``, shape ``(6N, 6N)``."""
    n = np.asarray(x).shape[0]
    d = np.concatenate(
        [
            np.full(3 * n, 1.0 / (6.0 * np.pi * eta * a)),
            np.full(3 * n, 1.0 / (8.0 * np.pi * eta * a**3)),
        ]
    )
    return np.diag(d)


# --------------------------------------------------------------------------------------------------
# Ambient flow
# --------------------------------------------------------------------------------------------------


def strain_rate_and_vorticity(L):
    """Strain rate ``E = (L + L^T)/2`` and rotation rate ``Omega_i = -1/2 eps_ijk L_jk`` of ``L x``.

    For simple shear ``u = (gamma_dot y, 0, 0)`` (``L[0, 1] = gamma_dot``):
    ``Omega = (0, 0, -gamma_dot/2)``.
    """
    L = np.asarray(L, dtype=float)
    E = 0.5 * (L + L.T)
    omega = np.zeros(3)
    for i in range(3):
        for j in range(3):
            for k in range(3):
                omega[i] -= 0.5 * _levi_civita(i, j, k) * L[j, k]
    return E, omega


def _levi_civita(i, j, k) -> float:
    return float((i - j) * (j - k) * (k - i) / 2)


# --------------------------------------------------------------------------------------------------
# Mobility problem (prescribed bead forces and torques)
# --------------------------------------------------------------------------------------------------

LEVELS = ("free_drain", "ft", "fts")


def solve_mobility(x, F, T, a, eta, L, level):
    """Bead velocities for prescribed forces/torques (on the fluid) in the flow ``U_inf = L x``.

    Args:
        x: bead positions, shape ``(N, 3)``.
        F: forces exerted by the beads on the fluid, shape ``(N, 3)``.
        T: torques exerted by the beads on the fluid, shape ``(N, 3)``.
        a: bead radius.
        eta: viscosity.
        L: ambient velocity gradient, shape ``(3, 3)``.
        level: ``"free_drain"``, ``"ft"`` or ``"fts"``.

    Returns:
        ``(U, Om, SH)``: absolute bead velocities ``(N, 3)``, absolute angular velocities
        ``(N, 3)`` and hydrodynamic bead stresslets ``S^H`` ``(N, 3, 3)`` (free drain:
        ``(20/3)πηa³E`` per bead; FT: 0; FTS: ``-S`` from the stresslet solve, docs/physics.md §2.5).
    """
    x = np.asarray(x, dtype=float)
    F = np.asarray(F, dtype=float)
    T = np.asarray(T, dtype=float)
    n = x.shape[0]
    E, omega_inf = strain_rate_and_vorticity(L)
    u_inf = x @ np.asarray(L, dtype=float).T
    ft = np.concatenate([F.reshape(-1), T.reshape(-1)])
    SH = np.zeros((n, 3, 3))
    if level == "free_drain":
        rel = mobility_free_drain(x, a, eta) @ ft
        SH[:] = 20.0 / 3.0 * np.pi * eta * a**3 * E
    elif level == "ft":
        rel = mobility_ft(x, a, eta) @ ft
    elif level == "fts":
        m = grand_mobility(x, a, eta)
        m_uu, m_us = m[: 6 * n, : 6 * n], m[: 6 * n, 6 * n :]
        m_su, m_ss = m[6 * n :, : 6 * n], m[6 * n :, 6 * n :]
        e_inf = np.tile(tensor_to_vec5(E), n)
        s = np.linalg.solve(m_ss, -e_inf - m_su @ ft)
        rel = m_uu @ ft + m_us @ s
        for i in range(n):
            SH[i] = -vec5_to_tensor(s[5 * i : 5 * i + 5])
    else:
        raise ValueError(f"unknown level {level!r}; expected one of {LEVELS}")
    U = u_inf + rel[: 3 * n].reshape(n, 3)
    Om = omega_inf + rel[3 * n :].reshape(n, 3)
    return U, Om, SH


# --------------------------------------------------------------------------------------------------
# Rigid body (resistance formulation, docs/physics.md §2.5)
# --------------------------------------------------------------------------------------------------


def _cross_matrix(d) -> np.ndarray:
    """Matrix ``[d]_x`` with ``[d]_x v = d x v``."""
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


def sym0(A) -> np.ndarray:
    """Symmetric traceless part ``(A + A^T)/2 - tr(A)/3 I``."""
    A = np.asarray(A, dtype=float)
    return 0.5 * (A + A.T) - np.trace(A) / 3.0 * np.eye(3)


def rigid_body_response(x, a, eta, L, level, force=None, torque=None) -> dict:
    """Motion of a rigid cluster of beads in the flow ``U_inf = L x`` under external force/torque.

    Uses ``R = inv(M)`` for the level's mobility ``M`` and the rigid map ``K``:
    ``U_i - U_inf(x_i) = W_V + W_w x (x_i - x_c) - E (x_i - x_c)``, ``Omega_i - Omega_inf = W_w``
    and strain rows ``-e_inf``. Solves ``(K^T R K) W = [force; torque] - K^T R u~_inf`` and
    ``f = R (K W + u~_inf)``.

    Args:
        x: bead positions, shape ``(N, 3)``; centre ``x_c`` = mean of ``x``.
        a: bead radius.
        eta: viscosity.
        L: ambient velocity gradient, shape ``(3, 3)``.
        level: ``"free_drain"``, ``"ft"`` or ``"fts"``.
        force: total external force on the body, shape ``(3,)``, default 0.
        torque: total external torque about ``x_c``, shape ``(3,)``, default 0.

    Returns:
        dict with ``velocity`` (3,) (absolute, of ``x_c``), ``angular_velocity`` (3,) (absolute),
        ``stresslet`` (3, 3) (particle stresslet ``S_p = sum_i [S^H_i + sym0((x_i - x_c) F^H_i)]``),
        ``bead_forces`` and ``bead_torques`` (N, 3) (hydrodynamic, fluid on bead: ``F^H = -F``).
    """
    x = np.asarray(x, dtype=float)
    L = np.asarray(L, dtype=float)
    n = x.shape[0]
    force = np.zeros(3) if force is None else np.asarray(force, dtype=float)
    torque = np.zeros(3) if torque is None else np.asarray(torque, dtype=float)
    E, omega_inf = strain_rate_and_vorticity(L)
    xc = x.mean(axis=0)
    d = x - xc

    if level == "free_drain":
        m = mobility_free_drain(x, a, eta)
    elif level == "ft":
        m = mobility_ft(x, a, eta)
    elif level == "fts":
        m = grand_mobility(x, a, eta)
    else:
        raise ValueError(f"unknown level {level!r}; expected one of {LEVELS}")
    size = m.shape[0]
    R = np.linalg.inv(m)

    K = np.zeros((size, 6))
    u_tilde = np.zeros(size)
    for i in range(n):
        K[3 * i : 3 * i + 3, 0:3] = np.eye(3)
        K[3 * i : 3 * i + 3, 3:6] = -_cross_matrix(d[i])  # W_w x d_i = -d_i x W_w
        K[3 * n + 3 * i : 3 * n + 3 * i + 3, 3:6] = np.eye(3)
        u_tilde[3 * i : 3 * i + 3] = -E @ d[i]
    if level == "fts":
        u_tilde[6 * n :] = np.tile(-tensor_to_vec5(E), n)

    rhs = np.concatenate([force, torque]) - K.T @ R @ u_tilde
    W = np.linalg.solve(K.T @ R @ K, rhs)
    f = R @ (K @ W + u_tilde)

    bead_forces = -f[: 3 * n].reshape(n, 3)
    bead_torques = -f[3 * n : 6 * n].reshape(n, 3)
    if level == "fts":
        bead_stresslets = np.array([-vec5_to_tensor(f[6 * n + 5 * i : 6 * n + 5 * i + 5]) for i in range(n)])
    elif level == "free_drain":
        bead_stresslets = np.array([20.0 / 3.0 * np.pi * eta * a**3 * E for _ in range(n)])
    else:
        bead_stresslets = np.zeros((n, 3, 3))

    stresslet = np.zeros((3, 3))
    for i in range(n):
        stresslet += bead_stresslets[i] + sym0(np.outer(d[i], bead_forces[i]))

    return {
        "velocity": W[0:3] + L @ xc,
        "angular_velocity": W[3:6] + omega_inf,
        "stresslet": stresslet,
        "bead_forces": bead_forces,
        "bead_torques": bead_torques,
    }
