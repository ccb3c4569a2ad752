"""`jaxfiber scene`: the default scene as TOML, the table of scene keys, or the bundled scenes."""

from __future__ import annotations

from ._codes import EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser(
        "scene",
        help="show the default scene, the table of scene keys or the bundled scenes",
        description="Show the default scene (--show-default), every scene key (--keys) or the bundled scenes (--list).",
    )
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--show-default", action="store_true", help="print the default scene as TOML")
    what.add_argument("--keys", action="store_true", help="print every scene key with its unit and default")
    what.add_argument("--list", action="store_true", help="list the bundled scenes")


def handle(args) -> int:
    from ..scene import BUNDLED_SCENES, default_scene, keys_table

    if args.show_default:
        print(default_scene().to_toml(), end="")
    elif args.keys:
        print(keys_table())
    else:
        print("\n".join(BUNDLED_SCENES))
    return EXIT_OK
