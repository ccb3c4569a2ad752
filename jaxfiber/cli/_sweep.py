"""`jaxfiber sweep SCENE --vary KEY=V1,V2 [--vary ...] [--zip] [--chunk-size K] -o SWEEP.h5`.

Runs many values of scene parameters as one vmapped program (`jaxfiber.apps.sweep`) and writes one HDF5 file.
The summary goes to stdout, the progress bar to stderr. Exit status 0 when every member succeeded, 1 when some
failed (their statuses are in the file), 2 on bad input (see `jaxfiber.cli._codes`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence

import numpy as np

from ._codes import EXIT_FAILED_RUN, EXIT_OK

_RANGE = re.compile(r"(linspace|geomspace)\(([^,()]*),([^,()]*),([^,()]*)\)")
_VALID = (
    "values are numbers, true/false, names, vectors [x,y,z] or ranges linspace(a,b,n) / geomspace(a,b,n) "
    "(n >= 1 values from a to b; geomspace: a, b of one sign, not 0), separated by commas"
)


class ValueRange(Sequence):
    """The values of `linspace(a,b,n)` or `geomspace(a,b,n)`, made only when first read: a sweep refuses a range
    too large for the machine (`jaxfiber.apps.sweep`'s memory guard) from its length alone."""

    def __init__(self, kind: str, a: float, b: float, n: int):
        self.kind, self.a, self.b, self.n = kind, a, b, n
        self._values = None

    def values(self) -> np.ndarray:
        if self._values is None:
            self._values = getattr(np, self.kind)(self.a, self.b, self.n)
        return self._values

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i):
        return self.values()[i]

    def __iter__(self):
        return iter(self.values().tolist())

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.values(), dtype=dtype)

    def __repr__(self) -> str:
        return f"{self.kind}({self.a:g}, {self.b:g}, {self.n})"


class ValueChain(Sequence):
    """Plain values and ranges in the order given (`100,geomspace(100,1000,5)`), made only when first read, so that
    a range mixed with plain values is refused from its length alone too (`jaxfiber.apps.sweep`'s memory guard)."""

    def __init__(self, pieces: Sequence[Sequence]):
        self.pieces = tuple(pieces)
        self._values = None

    def values(self) -> list:
        if self._values is None:
            self._values = [v for piece in self.pieces for v in piece]
        return self._values

    def __len__(self) -> int:
        return sum(len(piece) for piece in self.pieces)

    def __getitem__(self, i):
        return self.values()[i]

    def __iter__(self):
        return iter(self.values())

    def __repr__(self) -> str:
        return ",".join(repr(p) if isinstance(p, ValueRange) else ",".join(map(repr, p)) for p in self.pieces)


def _split_top(text: str) -> list[str]:
    """`text` split at the commas outside parentheses and brackets."""
    items, depth, start = [], 0, 0
    for i, c in enumerate(text):
        depth += c in "([" and 1 or c in ")]" and -1 or 0
        if c == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item.strip() for item in items]


def _range(key: str, item: str) -> ValueRange:
    match = _RANGE.fullmatch(item.replace(" ", ""))
    if not match:
        raise ValueError(f"--vary {key}: {item!r} is not a value; {_VALID}.")
    kind, *numbers = match.groups()
    try:
        a, b, n = (float(v) for v in numbers)
    except ValueError:
        raise ValueError(f"--vary {key}: {item!r} needs numbers a, b, n; {_VALID}.") from None
    if not (np.isfinite(a) and np.isfinite(b)) or n != int(n) or n < 1:
        raise ValueError(f"--vary {key}: {item!r}: a and b must be finite and n a whole number >= 1; {_VALID}.")
    if kind == "geomspace" and (a == 0 or b == 0 or (a < 0) != (b < 0)):
        raise ValueError(f"--vary {key}: {item!r}: geomspace needs a and b of one sign, not 0; {_VALID}.")
    return ValueRange(kind, a, b, int(n))


def parse_vary(text: str) -> tuple[str, Sequence]:
    """`KEY=V1,V2,...` → `(key, values)`. Values: numbers, true/false, strings; vectors as `[1,0,0],[0,1,0]`;
    ranges `linspace(a,b,n)` and `geomspace(a,b,n)` (n values from a to b, in the key's unit; a range alone is a
    `ValueRange`, computed when read, and ranges mixed with values a `ValueChain`, the same). A bad value names
    the key and what is valid."""
    if "=" not in text:
        raise ValueError(f"--vary takes KEY=V1,V2,..., got {text!r}.")
    key, _, rhs = text.partition("=")
    key, rhs = key.strip(), rhs.strip()
    if not rhs:
        raise ValueError(f"--vary {key}: no values; {_VALID}.")
    if "(" not in rhs and ")" not in rhs:
        try:
            return key, json.loads(f"[{rhs}]")
        except json.JSONDecodeError:
            return key, [v.strip() for v in rhs.split(",")]
    items = _split_top(rhs)
    if len(items) == 1:
        return key, _range(key, items[0])
    pieces: list = []
    for item in items:
        if "(" in item or ")" in item:
            pieces.append(_range(key, item))
            continue
        try:
            value = json.loads(item)
        except json.JSONDecodeError:
            value = item
        if pieces and isinstance(pieces[-1], list):
            pieces[-1].append(value)
        else:
            pieces.append([value])
    return key, ValueChain(pieces)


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
    p.add_argument(
        "--ignore-memory-limit",
        action="store_true",
        help="run even when the estimated memory (members x chunk) exceeds what the machine has available",
    )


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
        check_memory=not args.ignore_memory_limit,
    )
    return EXIT_OK if bool(result.ok.all()) else EXIT_FAILED_RUN
