"""Time integration with diffrax: `simulate`, its `Solution`, the solver registry and the outcome of a run."""

from ._simulate import (
    ADJOINTS as ADJOINTS,
    SOLVERS as SOLVERS,
    Solution as Solution,
    last_finite_index as last_finite_index,
    result_message as result_message,
    simulate as simulate,
)
