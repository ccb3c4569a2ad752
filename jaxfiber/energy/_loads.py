r"""Loads on chosen beads: lab-frame forces and torques, constant or scaled by a profile of time $s(t)$.

Bead $b_k$ (one of `beads`) carries the force $s(t) F_k$ (force) and the torque $s(t) T_k$ (force·length), fixed in
the lab frame. The forces are the exact gradient of the potential $U = -s(t)\sum_k F_k\cdot x_{b_k}$
(`load_energy`; `jax.grad`, as for every energy term). A constant lab-frame torque has no potential on the rotation
group (its work form $T\cdot\omega\,dt$ is not closed), so the torques are added directly as generalized torques
(the convention of `jaxfiber.forces.generalized_forces`: $T_i$ conjugate to a lab-frame rotation of bead $i$).

Time profiles $s(t)$ (dimensionless): `None` (constant, $s = 1$; the time is then absent from the compiled
program), `StepProfile` (piecewise constant) and `SineProfile` ($\sin(2\pi f t + \varphi)$).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array


def load_energy(positions, beads, forces):
    r"""$-\sum_k F_k\cdot x_{b_k}$ (force·length): `beads` `(K,)` indices, `forces` `(K, 3)` (force)."""
    return -jnp.sum(positions[beads] * forces)


class StepProfile(eqx.Module):
    r"""Piecewise-constant $s(t)$: `factors[k]` for `times[k-1] ≤ t < times[k]` (`factors` one longer than `times`).

    Attributes:
        times: `(K,)` increasing switching times (time).
        factors: `(K+1,)` the factor before the first switch, then after each (dimensionless).
    """

    times: Array = eqx.field(converter=jnp.asarray)
    factors: Array = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if self.times.ndim != 1 or self.factors.shape != (self.times.shape[0] + 1,):
            raise ValueError(
                f"`factors` must hold one value more than `times` (time), got shapes {self.factors.shape} and "
                f"{self.times.shape}."
            )

    def __call__(self, t, dtype):
        k = jnp.searchsorted(self.times.astype(dtype), jnp.asarray(t, dtype), side="right")
        return self.factors.astype(dtype)[k]


class SineProfile(eqx.Module):
    r"""$s(t) = \sin(2\pi f t + \varphi)$: `frequency` $f$ (1/time), `phase` $\varphi$ (rad)."""

    frequency: Array = eqx.field(converter=jnp.asarray)
    phase: Array = eqx.field(converter=jnp.asarray, default=0.0)

    def __call__(self, t, dtype):
        f, phase = self.frequency.astype(dtype), self.phase.astype(dtype)
        return jnp.sin(2 * jnp.pi * f * jnp.asarray(t, dtype) + phase)


class BeadLoads(eqx.Module):
    """Forces and torques on chosen beads, lab frame, times a profile $s(t)$ (module docstring).

    Attributes:
        beads: the loaded beads, non-negative indices (static).
        force: `(K, 3)` force on each loaded bead (force), or `None`.
        torque: `(K, 3)` torque on each loaded bead (force·length), or `None`.
        profile: `StepProfile`, `SineProfile`, or `None` for a constant load.
    """

    name: ClassVar[str] = "loads"
    beads: tuple[int, ...] = eqx.field(static=True)
    force: Array | None = None
    torque: Array | None = None
    profile: StepProfile | SineProfile | None = None

    def __check_init__(self):
        k = len(self.beads)
        if k == 0 or any(not isinstance(b, int) or b < 0 for b in self.beads):
            raise ValueError(f"`beads` must be a non-empty tuple of non-negative bead indices, got {self.beads}.")
        if self.force is None and self.torque is None:
            raise ValueError("A load needs a `force` (force) or a `torque` (force·length).")
        for name, v in (("force", self.force), ("torque", self.torque)):
            if v is not None and jnp.shape(v) != (k, 3):
                raise ValueError(f"`{name}` must have shape ({k}, 3), one vector per loaded bead, got {jnp.shape(v)}.")

    @property
    def time_dependent(self) -> bool:
        """Whether the load needs the time (a profile is set)."""
        return self.profile is not None

    def scaled(self, scale) -> BeadLoads:
        """The same loads with every force and torque multiplied by `scale` (dimensionless, a scalar; traced
        values welcome: the fit's load scale); beads and profile unchanged."""
        scale = jnp.asarray(scale)
        times = lambda v: None if v is None else scale.astype(v.dtype) * v  # noqa: E731
        return BeadLoads(self.beads, times(self.force), times(self.torque), self.profile)

    def factor(self, t, dtype):
        """$s(t)$ (dimensionless); 1 for a constant load, where `t` may be `None`."""
        if self.profile is None:
            return jnp.ones((), dtype)
        if t is None:
            raise ValueError("A time-dependent load needs the time `t`: pass it to `dynamics`/`diagnostics`.")
        return self.profile(t, dtype)

    def energy(self, positions, t=None):
        """Potential of the forces at time `t` (force·length); zero without forces."""
        dtype = positions.dtype
        if self.force is None:
            return jnp.zeros((), dtype)
        return self.factor(t, dtype) * load_energy(positions, np.asarray(self.beads), self.force.astype(dtype))

    def bead_torques(self, positions, t=None):
        """The torques `(N, 3)` on every bead (force·length, zero off the loaded beads), added directly."""
        out = jnp.zeros_like(positions)
        if self.torque is None:
            return out
        dtype = positions.dtype
        return out.at[np.asarray(self.beads)].add(self.factor(t, dtype) * self.torque.astype(dtype))


def bead_loads(beads, n_beads: int, *, force=None, torque=None, profile=None, dtype=None) -> BeadLoads:
    """A `BeadLoads` on `beads` (indices; negative ones count from the end, -1 the last bead) of a chain of
    `n_beads`. `force` (force) and `torque` (force·length): one vector `(3,)` or `(1, 3)` for every loaded bead or
    one per bead `(K, 3)`; `profile`: `StepProfile`, `SineProfile` or `None` (constant). Host-side set-up: raises
    `ValueError` for an index out of range or given twice, or a vector of the wrong shape."""
    dtype = dtype or jnp.result_type(float)
    index = [int(b) for b in np.atleast_1d(np.asarray(beads))]
    bad = [b for b in index if not -n_beads <= b < n_beads]
    if bad:
        allowed = f"{-n_beads} … {n_beads - 1}"
        raise ValueError(f"Bead index {bad[0]} is out of range for {n_beads} beads (allowed {allowed}).")
    index = [b % n_beads for b in index]
    if len(set(index)) != len(index):
        raise ValueError(f"A bead is loaded twice: beads {list(beads)} of {n_beads}.")

    def per_bead(v):
        if v is None:
            return None
        v = np.asarray(v, float)
        if v.shape not in ((3,), (1, 3), (len(index), 3)):
            raise ValueError(f"A load vector must be (3,) or one per loaded bead ({len(index)}, 3), got {v.shape}.")
        return jnp.asarray(np.broadcast_to(v, (len(index), 3)), dtype)

    return BeadLoads(tuple(index), per_bead(force), per_bead(torque), profile)
