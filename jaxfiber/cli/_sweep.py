"""`jaxfiber sweep`: its parser and handler (the application is `jaxfiber.apps`)."""

from __future__ import annotations


def add_parser(sub) -> None:
    from ..apps._sweep import add_sweep_parser

    add_sweep_parser(sub)


def handle(args) -> int:
    from ..apps._sweep import run_sweep_command

    return run_sweep_command(args)
