"""Time integration with diffrax: `simulate`, its `Solution`, the solver registry and the outcome of a run."""

from ._auto import STIFF_RATIO as STIFF_RATIO, SolverChoice as SolverChoice, choose_solver as choose_solver
from ._esdirk import StiffESDIRK as StiffESDIRK
from ._problem import IntegratorOptions as IntegratorOptions, Problem as Problem
from ._rosenbrock import RosenbrockW as RosenbrockW
from ._simulate import Solution as Solution, simulate as simulate
from ._solvers import ADJOINTS as ADJOINTS, SOLVERS as SOLVERS, SolverEntry as SolverEntry
from ._status import (
    NON_FINITE as NON_FINITE,
    last_finite_index as last_finite_index,
    result_message as result_message,
    solver_message as solver_message,
)
