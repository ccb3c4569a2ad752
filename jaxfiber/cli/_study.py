"""`jaxfiber study {rigid,flexible,stiff-limit,all} [--out DIR] [--quick]`: the rheology studies → CSV + PNG.

Each study (`jaxfiber.apps.study`) writes its tables and figures into `--out` and prints one line per run and one
per study (wall time, s) on stdout. The entry point has enabled float64, which the studies need.
"""

from __future__ import annotations

import time

from ._codes import EXIT_OK

_CHOICES = ("rigid", "flexible", "stiff-limit")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "study",
        help="run a rheology study (rigid, flexible, stiff-limit) → CSV + PNG",
        description="Run a rheology study of a single fiber in simple shear and write its CSV tables and PNG "
        "figures: rigid chains by exact quadrature, flexible chains over a stiffness sweep, or the stiff limit.",
    )
    p.add_argument("which", choices=[*_CHOICES, "all"], help="which study (all: the three in turn)")
    p.add_argument(
        "--out", default="study", metavar="DIR", help="output folder for CSV tables and PNG figures (default: study)"
    )
    p.add_argument("--quick", action="store_true", help="a tiny subset (a minute or two)")


def handle(args) -> int:
    from ..apps.study import STUDIES

    names = list(STUDIES) if args.which == "all" else [args.which]
    for name in names:
        t = time.perf_counter()
        STUDIES[name](args.out, quick=args.quick)
        print(f"study {name}: {time.perf_counter() - t:.1f} s → {args.out}", flush=True)
    return EXIT_OK
