"""`jaxfiber sweep SCENE --vary KEY=V1,V2 [--vary ...] [--zip] [--chunk-size K] -o SWEEP.h5`.

Runs many values of scene parameters as one vmapped program (`jaxfiber.apps.sweep`) and writes one HDF5 file.
The summary goes to stdout, the progress bar to stderr. Exit status 0 when every member succeeded, 1 when some
failed (their statuses are in the file), 2 on bad input (see `jaxfiber.cli._codes`).
"""

from __future__ import annotations

import json
import re

import numpy as np

from ._codes import EXIT_FAILED_RUN, EXIT_OK

_RANGE = re.compile(r"(linspace|geomspace)\(\s*([^,]+),\s*([^,]+),\s*(\d+)\s*\)")


def parse_vary(text: str) -> tuple[str, list]:
    """`KEY=V1,V2,...` → `(key, values)`. Values: numbers, true/false, strings; vectors as `[1,0,0],[0,1,0]`;
    ranges `linspace(a,b,n)` and `geomspace(a,b,n)` (n values from a to b, in the key's unit)."""
    if "=" not in text:
        raise ValueError(f"--vary takes KEY=V1,V2,..., got {text!r}.")
    key, _, rhs = text.partition("=")
    key, rhs = key.strip(), rhs.strip()
    if not rhs:
        raise ValueError(f"--vary {key}: no values.")
    match = _RANGE.fullmatch(rhs)
    if match:
        fn, a, b, n = match.groups()
        return key, list(getattr(np, fn)(float(a), float(b), int(n)))
    try:
        values = json.loads(f"[{rhs}]")
    except json.JSONDecodeError:
        values = [v.strip() for v in rhs.split(",")]
    return key, values


def parse_vary_options(texts) -> dict:
    """The `--vary` options → the `vary` mapping of `jaxfiber.apps.sweep` (a key given twice is an error)."""
    vary = {}
    for text in texts:
        key, values = parse_vary(text)
        if key in vary:
            raise ValueError(f"--vary {key} is given twice.")
        vary[key] = values
    return vary


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run many values of scene parameters as one vmapped program",
        description="Run the members of a parameter sweep (the outer product of the --vary values, or with --zip "
        "their i-th values) as one compiled, vmapped program and write them to one HDF5 file. Only parameter "
        "values may vary, never the model's structure. Exit status 1 when some member failed.",
    )
    p.add_argument("scene", help="scene TOML file or bundled scene name")
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="a scene key and its values (repeat for more keys); linspace(a,b,n) / geomspace(a,b,n) "
        "ranges; vectors as [1,0,0],[0,1,0]; also fiber.initial.angle (rad, in the x-y plane)",
    )
    p.add_argument(
        "--zip",
        action="store_true",
        help="pair the i-th values of every key instead of the outer product",
    )
    p.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        metavar="K",
        help="members per compiled call (default: all); bounds memory",
    )
    p.add_argument("-o", "--output", default="sweep.h5", metavar="SWEEP.h5", help="HDF5 output (default: sweep.h5)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")


def handle(args) -> int:
    from ..apps import sweep
    from ..scene import load_scene

    vary = parse_vary_options(args.vary)
    result = sweep(
        load_scene(args.scene),
        vary,
        zip=args.zip,
        chunk_size=args.chunk_size,
        output=args.output,
        force=args.force,
        progress=not args.quiet,
    )
    return EXIT_OK if bool(result.ok.all()) else EXIT_FAILED_RUN
