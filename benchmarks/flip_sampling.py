"""How many saves per period a period average of [η] needs: the rigid chain's own orbit sampled uniformly in time.

A straight chain of N touching beads (radius 1, η = 1, simple shear γ̇ = 1) tumbles on its Jeffery orbit and spends
most of the period nearly aligned with the flow; its stress peaks in the short flip. This script takes the exact
orbit (`jaxfiber.analysis.rigid_in_plane_orbit`, 2048 angles over the half turn; the time t(φ) by the trapezoid
rule of 1/|φ̇|), samples [η] at `per` equally spaced times per period (linear interpolation in φ, where [η] is
smooth), at 7 phases of the sampling grid, and prints the range of the relative error of the sample mean against
the exact orbit average. This is what limits `bench_stiff.py`'s rigid-limit comparison of long chains (its saves
are uniform in time, 200 per period), not the integration: the tight reference shares the saves.

Usage::

    python benchmarks/flip_sampling.py                       # free drain, N = 10, 20, 30, 100 (~1 min)
    python benchmarks/flip_sampling.py --level ft --n 30 100
    python benchmarks/flip_sampling.py --quick                # N = 10, 30 (CI)

The residual error at 2000 and 20000 samples per period (≈ 1e-4 at N = 100) is this script's interpolation on its
2048 angles, not sampling. Prints only; nothing is written.
"""

from __future__ import annotations

import argparse

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxfiber.apps.study._common import rigid_orbit  # noqa: E402


def sampling_errors(n, level, per_period=(200, 2000, 20000), phases=7, n_angles=2048):
    """`(period γ̇T, exact ⟨[η]⟩, [(per, lowest, highest relative error)])` of uniform-in-time sample means."""
    period, mean, o = rigid_orbit(n, level, n_angles=n_angles)
    phi, f = np.asarray(o["phi"]), np.asarray(o["intrinsic_viscosity"])
    w = 1 / np.abs(np.asarray(o["phi_dot"]))
    dphi = phi[1] - phi[0]
    half = np.sum(w) * dphi  # the time of a half turn, after which the straight chain looks the same
    t_of_phi = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dphi), [half]])
    phis, fs = np.append(phi, np.pi), np.append(f, f[0])
    out = []
    for per in per_period:
        m = per // 2  # samples per half turn
        errs = []
        for shift in np.arange(phases) / phases:
            t = (np.arange(m) + shift) * (half / m)
            errs.append(np.interp(np.interp(t, t_of_phi[: len(phis)], phis), phis, fs).mean() / mean - 1)
        out.append((per, min(errs), max(errs)))
    return float(period), float(mean), out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--level", default="free_drain", choices=["free_drain", "ft", "fts"])
    p.add_argument("--n", type=int, nargs="+", default=[10, 20, 30, 100])
    p.add_argument("--quick", action="store_true", help="N = 10 and 30 only (CI)")
    a = p.parse_args(argv)
    if a.quick:
        a.n = [10, 30]
    for n in a.n:
        period, mean, rows = sampling_errors(n, a.level)
        ranges = "; ".join(f"{per}: {lo:+.1e} … {hi:+.1e}" for per, lo, hi in rows)
        print(f"N={n:3d} {a.level}: γ̇T {period:.1f}, exact ⟨[η]⟩ {mean:.4f}; error per samples/period: {ranges}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
