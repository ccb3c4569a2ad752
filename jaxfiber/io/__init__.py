"""Files: HDF5 trajectory, fit and sweep files (the only package that imports h5py; host side, never under jit)."""

from ._files import (
    TrajectoryFile as TrajectoryFile,
    read_fit as read_fit,
    read_output as read_output,
    read_sweep as read_sweep,
    write_fit as write_fit,
    write_sweep as write_sweep,
)
