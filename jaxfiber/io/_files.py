"""Former home of the file code, kept as re-exports for the modules that still import it from here
(`apps/_fit.py`, `apps/_sweep.py`, `tests/test_fit.py`, `tests/test_sweep.py`); new code imports `jaxfiber.io`."""

from ._common import package_versions as package_versions
from ._fit_file import read_fit as read_fit, write_fit as write_fit
from ._sweep_file import read_sweep as read_sweep, write_sweep as write_sweep
from ._trajectory import TrajectoryFile as TrajectoryFile, read_output as read_output
