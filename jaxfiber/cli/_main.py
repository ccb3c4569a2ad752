"""The `jaxfiber` command line: run scenes, plot outputs, show the scene schema.

    jaxfiber run [SCENE] [-o OUT.h5] [--resume] [--force] [--quiet]
    jaxfiber plot OUT.h5 [-o FIG.png]
    jaxfiber scene --show-default | --keys | --list
    jaxfiber study {rigid,flexible,stiff-limit,all} [--out DIR] [--quick]
    jaxfiber fit SCENE --target TARGET.h5 [--params k_b,k_t] [-o FIT.h5] ...
    jaxfiber sweep SCENE --vary KEY=V1,V2,... [--vary ...] [-o SWEEP.h5] ...

This entry point is the one place outside tests and notebooks that changes JAX's configuration: it
enables float64, which simulations need (see the package docstring), and runs CPU kernels single-threaded
unless `XLA_FLAGS` / `OPENBLAS_NUM_THREADS` are set (`prefer_single_threaded_cpu`). Errors print one line and exit
with status 2; a simulation that fails exits with status 1.
"""

from __future__ import annotations

import argparse
import os
import sys

EXIT_FAILED_RUN = 1
EXIT_ERROR = 2
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxfiber", description="Bead-chain fibers in Stokes flow.")
    sub = p.add_subparsers(dest="command", required=True, metavar="{run,plot,scene,study,fit,sweep}")

    run = sub.add_parser("run", help="simulate a scene and write an HDF5 trajectory")
    run.add_argument(
        "scene",
        nargs="?",
        help="scene TOML file or bundled scene name (default: the default scene)",
    )
    run.add_argument("-o", "--output", help="HDF5 output file (default: the scene's output.path)")
    run.add_argument("--resume", action="store_true", help="continue an interrupted run in the output file")
    run.add_argument("--force", action="store_true", help="overwrite an existing output file")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")

    plot = sub.add_parser("plot", help="plot snapshots and orientation of a trajectory file")
    plot.add_argument("output", help="HDF5 trajectory file")
    plot.add_argument("-o", "--png", help="PNG to write (default: the output path with .png)")

    scene = sub.add_parser("scene", help="show the default scene or the table of scene keys")
    what = scene.add_mutually_exclusive_group(required=True)
    what.add_argument("--show-default", action="store_true", help="print the default scene as TOML")
    what.add_argument("--keys", action="store_true", help="print every scene key with its unit and default")
    what.add_argument("--list", action="store_true", help="list the bundled scenes")

    from ..apps._fit import add_fit_parser
    from ..apps._study import add_study_parser
    from ..apps._sweep import add_sweep_parser

    add_study_parser(sub)
    add_fit_parser(sub)
    add_sweep_parser(sub)
    return p


def _run(args) -> int:
    from ..apps._run import run_scene
    from ..scene._scene import default_scene, load_scene

    scene = load_scene(args.scene) if args.scene else default_scene()
    result = run_scene(scene, args.output, resume=args.resume, force=args.force, progress=not args.quiet)
    if not result.ok:
        print(f"jaxfiber: run {result.status}", file=sys.stderr)
        return EXIT_FAILED_RUN
    return 0


def _plot(args) -> int:
    import os

    from ..apps._plot import plot_output

    png = args.png or os.path.splitext(args.output)[0] + ".png"
    plot_output(args.output, png)
    print(f"wrote {png}")
    return 0


def _scene(args) -> int:
    from ..scene._keys import keys_table
    from ..scene._scene import BUNDLED_SCENES, default_scene

    if args.show_default:
        print(default_scene().to_toml(), end="")
    elif args.keys:
        print(keys_table())
    else:
        print("\n".join(BUNDLED_SCENES))
    return 0


def _study(args) -> int:
    from ..apps._study import run_study_command

    return run_study_command(args)


def _fit(args) -> int:
    from ..apps._fit import run_fit_command

    return run_fit_command(args)


def _sweep(args) -> int:
    from ..apps._sweep import run_sweep_command

    return run_sweep_command(args)


COMMANDS = {"run": _run, "plot": _plot, "scene": _scene, "study": _study, "fit": _fit, "sweep": _sweep}


def prefer_single_threaded_cpu() -> None:
    """Run XLA's CPU kernels and the LAPACK/OpenBLAS calls behind the Cholesky factorisations on one thread,
    unless the user chose (`XLA_FLAGS`, `OPENBLAS_NUM_THREADS` set). Measured on a shared 2-core machine
    (benchmarks/README.md, "Threads"): with default threading small FTS solves and whole runs stalled 10–100×
    under load; single-threaded they did not. Acts only before the first JAX computation of the process."""
    import jax._src.xla_bridge as xb

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if "XLA_FLAGS" not in os.environ and not xb.backends_are_initialized():
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"


def main(argv=None) -> int:
    """Entry point of the `jaxfiber` command; returns the exit status."""
    args = _parser().parse_args(argv)
    prefer_single_threaded_cpu()
    import jax

    jax.config.update("jax_enable_x64", True)  # simulations need float64; the library itself never does this
    try:
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print(
            "jaxfiber: interrupted; continue with `jaxfiber run SCENE -o OUT.h5 --resume`",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except (ValueError, OSError) as e:
        print(f"jaxfiber: error: {e}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
