"""`jaxfiber run`: simulate a scene and write an HDF5 trajectory."""

from __future__ import annotations

import sys

from ._codes import EXIT_FAILED_RUN, EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="simulate a scene and write an HDF5 trajectory")
    p.add_argument("scene", nargs="?", help="scene TOML file or bundled scene name (default: the default scene)")
    p.add_argument("-o", "--output", help="HDF5 output file (default: the scene's output.path)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in the output file")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")


def handle(args) -> int:
    from ..apps import run_scene
    from ..scene import default_scene, load_scene

    scene = load_scene(args.scene) if args.scene else default_scene()
    result = run_scene(scene, args.output, resume=args.resume, force=args.force, progress=not args.quiet)
    if not result.ok:
        print(f"jaxfiber: run {result.status}", file=sys.stderr)
        return EXIT_FAILED_RUN
    return EXIT_OK
