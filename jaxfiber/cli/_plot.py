"""`jaxfiber plot`: snapshots and orientation of a trajectory file, as a PNG."""

from __future__ import annotations

import os

from ._codes import EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="plot snapshots and orientation of a trajectory file",
        description="Write a PNG of a trajectory file: snapshots in the x–y plane, and the orientation and "
        "extension of the end-to-end vector against strain.",
    )
    p.add_argument("output", help="HDF5 trajectory file")
    p.add_argument("-o", "--png", help="PNG to write (default: the output path with .png)")


def handle(args) -> int:
    from ..apps import plot_output

    png = args.png or os.path.splitext(args.output)[0] + ".png"
    plot_output(args.output, png)
    print(f"wrote {png}")
    return EXIT_OK
