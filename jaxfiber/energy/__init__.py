"""Energy terms of a bead chain."""

from ._base import AbstractEnergy as AbstractEnergy
from ._elastic import (
    Bend as Bend,
    Stretch as Stretch,
    Twist as Twist,
    bend_energy as bend_energy,
    bond_deviation as bond_deviation,
    stretch_energy as stretch_energy,
    twist_energy as twist_energy,
)
from ._external import (
    BodyForce as BodyForce,
    ExcludedVolume as ExcludedVolume,
    body_force_energy as body_force_energy,
    excluded_volume_energy as excluded_volume_energy,
)
from ._loads import (
    BeadLoads as BeadLoads,
    SineProfile as SineProfile,
    StepProfile as StepProfile,
    bead_loads as bead_loads,
    load_energy as load_energy,
)
