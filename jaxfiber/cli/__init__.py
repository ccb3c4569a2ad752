"""The `jaxfiber` command line: every subcommand's parser and handler."""

from ._main import main as main
