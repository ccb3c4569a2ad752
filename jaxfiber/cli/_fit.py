"""`jaxfiber fit`: its parser and handler (the application is `jaxfiber.apps`)."""

from __future__ import annotations


def add_parser(sub) -> None:
    from ..apps._fit import add_fit_parser

    add_fit_parser(sub)


def handle(args) -> int:
    from ..apps._fit import run_fit_command

    return run_fit_command(args)
