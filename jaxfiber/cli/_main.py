"""The `jaxfiber` command line: the parser of every subcommand (one module each) and the entry point.

    jaxfiber run [SCENE] [-o OUT.h5] [--resume] [--force] [--quiet]
    jaxfiber plot OUT.h5 [-o FIG.png]
    jaxfiber scene --show-default | --keys | --list
    jaxfiber study {rigid,flexible,stiff-limit,all} [--out DIR] [--quick]
    jaxfiber fit SCENE --target TARGET.h5 [--params k_b,k_t] [-o FIT.h5] ...
    jaxfiber sweep SCENE --vary KEY=V1,V2,... [--vary ...] [-o SWEEP.h5] ...

This entry point is the one place outside tests and notebooks that changes JAX's configuration: it
enables float64, which simulations need (see the package docstring), runs CPU kernels single-threaded
unless `XLA_FLAGS` / `OPENBLAS_NUM_THREADS` are set (`prefer_single_threaded_cpu`), and keeps freed memory in the
process (`retain_freed_memory`). Exit statuses are those of
`_codes`: errors print one line and exit with 2, a failed simulation exits with 1, Ctrl-C with 130 (`jaxfiber run`
then prints the command that resumes it).
"""

from __future__ import annotations

import argparse
import os
import sys

from . import _fit, _plot, _run, _scene, _study, _sweep
from ._codes import EXIT_ERROR, EXIT_INTERRUPTED

SUBCOMMANDS = {"run": _run, "plot": _plot, "scene": _scene, "study": _study, "fit": _fit, "sweep": _sweep}
"""Each subcommand's module: `add_parser(subparsers)` and `handle(args) -> exit status`."""


def parser() -> argparse.ArgumentParser:
    """The `jaxfiber` argument parser, one subparser per entry of `SUBCOMMANDS`."""
    p = argparse.ArgumentParser(prog="jaxfiber", description="Bead-chain fibers in Stokes flow.")
    sub = p.add_subparsers(dest="command", required=True, metavar="{" + ",".join(SUBCOMMANDS) + "}")
    for module in SUBCOMMANDS.values():
        module.add_parser(sub)
    return p


def prefer_single_threaded_cpu() -> None:
    """Run XLA's CPU kernels and the LAPACK/OpenBLAS calls behind the Cholesky factorisations on one thread,
    unless the user chose (`XLA_FLAGS`, `OPENBLAS_NUM_THREADS` set). Measured on a shared 2-core machine
    (benchmarks/README.md, "Threads"): with default threading small FTS solves and whole runs stalled 10–100×
    under load; single-threaded they did not. Acts only before the first JAX computation of the process."""
    from .._cpu import _jax_backend_started

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if "XLA_FLAGS" not in os.environ and not _jax_backend_started():
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"


def configure_jax() -> None:
    """Single-threaded CPU kernels (`prefer_single_threaded_cpu`), freed memory kept for the next call
    (`jaxfiber._cpu.retain_freed_memory`, before the first computation) and float64, which simulations need; the library
    itself never does this."""
    prefer_single_threaded_cpu()
    from .._cpu import retain_freed_memory

    retain_freed_memory()
    import jax

    jax.config.update("jax_enable_x64", True)


def main(argv=None) -> int:
    """Entry point of the `jaxfiber` command; returns the exit status."""
    args = parser().parse_args(argv)
    configure_jax()
    try:
        return SUBCOMMANDS[args.command].handle(args)
    except KeyboardInterrupt:  # a handler that can say how to continue catches it itself
        print(f"jaxfiber: {args.command} interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError, MemoryError) as e:  # MemoryError: a guard's refusal, with the way out
        print(f"jaxfiber: error: {e}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
