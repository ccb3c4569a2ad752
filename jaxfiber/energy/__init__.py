"""Energy terms of a bead chain."""

from ._base import AbstractEnergy as AbstractEnergy
from ._elastic import Bending as Bending, Stretching as Stretching, Torsion as Torsion, bending_energy as bending_energy, bond_deviation as bond_deviation, stretching_energy as stretching_energy, torsion_energy as torsion_energy
from ._external import BodyForce as BodyForce, ExcludedVolume as ExcludedVolume, body_force_energy as body_force_energy, excluded_volume_energy as excluded_volume_energy
