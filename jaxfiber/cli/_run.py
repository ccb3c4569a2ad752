"""`jaxfiber run`: simulate a scene and write an HDF5 trajectory (resumable after Ctrl-C)."""

from __future__ import annotations

import os
import shlex
import signal
import sys

from ._codes import EXIT_FAILED_RUN, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED


def add_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="simulate a scene and write an HDF5 trajectory",
        description="Simulate a scene segment by segment into an HDF5 trajectory file; Ctrl-C keeps what was "
        "computed, and --resume continues it.",
    )
    p.add_argument("scene", nargs="?", help="scene TOML file or bundled scene name (default: the default scene)")
    p.add_argument("-o", "--output", help="HDF5 output file (default: the scene's output.path)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in the output file")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")
    p.add_argument(
        "--ignore-memory-limit",
        action="store_true",
        help="run even when the estimated memory exceeds what the machine has available",
    )


def resume_command(scene: str | None, output: str) -> str:
    """The command line that continues an interrupted run of `scene` (None: the default scene) into `output`."""
    words = ["jaxfiber", "run", *([scene] if scene else []), "-o", output, "--resume"]
    return " ".join(shlex.quote(w) for w in words)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be, so that a terminated run stops as an interrupted one does."""


def _raise_terminated(signum, frame):
    raise Terminated


def handle(args) -> int:
    from ..apps import run_scene
    from ..io import WriteError
    from ..scene import default_scene, load_scene

    scene = load_scene(args.scene) if args.scene else default_scene()
    output = args.output or scene["output.path"]
    previous = signal.signal(signal.SIGTERM, _raise_terminated)  # SIGTERM (a job scheduler, kill) as Ctrl-C
    try:
        result = run_scene(
            scene,
            output,
            resume=args.resume,
            force=args.force,
            progress=not args.quiet,
            check_memory=not args.ignore_memory_limit,
        )
    except KeyboardInterrupt as e:
        what = "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
        hint = f"; continue with `{resume_command(args.scene, output)}`" if os.path.exists(output) else ""
        print(f"jaxfiber: {what}{hint}", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED
    except WriteError as e:
        print(f"jaxfiber: run failed: {e}", file=sys.stderr)
        return EXIT_FAILED_RUN
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not result.ok:
        print(f"jaxfiber: run {result.status}", file=sys.stderr)
        return EXIT_FAILED_RUN
    return EXIT_OK
