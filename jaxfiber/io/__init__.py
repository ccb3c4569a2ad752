"""Files: HDF5 trajectory, fit and sweep files (the only package that imports h5py; host side, never under jit).

One module per kind of file, each documenting its layout (datasets, their shapes and units, attributes):

* `_trajectory.py`: trajectory files of `jaxfiber run` (`TrajectoryFile`, `read_output`), with HDF5 dimension
  scales so that `xarray.open_dataset(path, engine="h5netcdf")` names every axis (`time`, `bead`, `xyz`, ...);
* `_fit_file.py`: fit files of `jaxfiber fit` (`write_fit`, `read_fit`);
* `_sweep_file.py`: sweep files of `jaxfiber sweep` (`write_sweep`, `read_sweep`);
* `_common.py`: what they share: `create_or_refuse` (a new file, or an existing one only with `force`, CLI
  `--force`), `check_new_output` (the same test, before a long computation), `package_versions`.
"""

from ._common import (
    check_new_output as check_new_output,
    create_or_refuse as create_or_refuse,
    open_h5 as open_h5,
    package_versions as package_versions,
)
from ._fit_file import read_fit as read_fit, write_fit as write_fit
from ._sweep_file import read_sweep as read_sweep, write_sweep as write_sweep
from ._trajectory import (
    DIMENSIONS as DIMENSIONS,
    UNITS as UNITS,
    TrajectoryFile as TrajectoryFile,
    WriteError as WriteError,
    read_output as read_output,
    trajectory_attrs as trajectory_attrs,
    unit_of as unit_of,
)
