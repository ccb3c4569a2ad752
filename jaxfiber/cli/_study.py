"""`jaxfiber study`: its parser and handler (the application is `jaxfiber.apps`)."""

from __future__ import annotations


def add_parser(sub) -> None:
    from ..apps._study import add_study_parser

    add_study_parser(sub)


def handle(args) -> int:
    from ..apps._study import run_study_command

    return run_study_command(args)
