"""`jaxfiber fit`: fit stiffnesses, moduli or the load magnitude of a scene to a target trajectory (the application is
`jaxfiber.apps.fit`).

    jaxfiber fit SCENE --target TARGET.h5 [--params k_b,k_t] [--loss positions] [--optimizer lbfgs] ... -o FIT.h5

Progress goes to stderr, the fit's summary to stdout. Exit status `EXIT_OK` when the fit converged,
`EXIT_FAILED_RUN` when it did not (the file holds what it reached); bad input (`EXIT_ERROR`) is reported by the
entry point.
"""

from __future__ import annotations

from ..apps._fit import DEFAULT_OPTIMIZER, LOSSES, OPTIMIZERS
from ..integrate import ADJOINTS
from ._codes import EXIT_FAILED_RUN, EXIT_OK


def add_parser(sub) -> None:
    """Add the `fit` subcommand to an `argparse` subparsers object."""
    p = sub.add_parser(
        "fit",
        help="fit stiffnesses, moduli or the load magnitude of a scene to a target trajectory",
        description="Fit elastic parameters (and the magnitude of the scene's [loads]) of a scene so that its "
        "simulation matches a target trajectory, by "
        "gradients through the whole solve (optimised in log space, from the scene's values).",
    )
    p.add_argument("scene", help="scene TOML file or bundled scene name (its values are the starting point)")
    p.add_argument("--target", required=True, help="HDF5 file written by `jaxfiber run` (datasets time, positions)")
    p.add_argument(
        "--params",
        default="bend_stiffness",
        help="comma-separated parameters: stretch_stiffness (force/length), bend_stiffness, twist_stiffness "
        "(force·length), youngs_modulus, shear_modulus (force/length²), load_scale (dimensionless factor on "
        "every [loads] force and torque, from 1), or k_s,k_b,k_t,E,G,s_F (default: bend_stiffness)",
    )
    p.add_argument(
        "--loss",
        default="positions",
        choices=LOSSES,
        help="what to compare: positions, final_shape (last save, centroid removed), end_to_end, curvature "
        "(default: positions)",
    )
    p.add_argument(
        "--optimizer",
        default=DEFAULT_OPTIMIZER,
        choices=OPTIMIZERS,
        help="lbfgs (optax L-BFGS direction, weak Wolfe line search; as README.md recommends) or adam "
        f"(default: {DEFAULT_OPTIMIZER})",
    )
    p.add_argument("--iterations", type=int, default=100, help="most optimizer updates (default: 100)")
    p.add_argument(
        "--learning-rate",
        type=float,
        default=None,
        help="step per unit log-parameter (default: adam 0.1; lbfgs: the line search's first trial, 1)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=1e-6,
        help="converged when |grad| w.r.t. the log-parameters, or the relative loss decrease, is below it "
        "(default: 1e-6)",
    )
    p.add_argument(
        "--adjoint",
        default="recursive_checkpoint",
        choices=tuple(ADJOINTS),
        help="how gradients flow through the solve (default: recursive_checkpoint)",
    )
    p.add_argument("-o", "--output", default="fit.h5", help="HDF5 file for the fit history (default: fit.h5)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")
    p.add_argument(
        "--ignore-memory-limit",
        action="store_true",
        help="fit even when the estimated memory of the gradient through the solve exceeds what the machine has",
    )


def handle(args) -> int:
    """Run `jaxfiber fit` from parsed arguments; `EXIT_OK` when the fit converged, `EXIT_FAILED_RUN` when not.

    Raises:
        FileExistsError: the output exists and `--force` is not given; FileNotFoundError: its folder is missing
            (both checked before the fit; the entry point exits with `EXIT_ERROR`).
    """
    from ..apps import fit
    from ..io import check_new_output
    from ..scene import load_scene

    check_new_output(args.output, force=args.force)
    scene = load_scene(args.scene)
    result = fit(
        scene,
        args.target,
        args.params,
        loss=args.loss,
        optimizer=args.optimizer,
        learning_rate=args.learning_rate,
        max_iterations=args.iterations,
        tolerance=args.tolerance,
        adjoint=args.adjoint,
        progress=not args.quiet,
        check_memory=not args.ignore_memory_limit,
    )
    result.save(args.output, force=True)
    if not args.quiet:
        print(result.summary())
        print(f"  output {args.output}")
    return EXIT_OK if result.converged else EXIT_FAILED_RUN
