"""Griffe extension for the API reference: a redundant alias (`from ._x import A as A`) marks `A` as public.

jaxfiber's `__init__` modules re-export their public names with that idiom (PEP 484's explicit re-export) instead
of an `__all__`; Griffe treats imported names as private unless told, so without this the reference pages would
be empty. Loaded by mkdocstrings through `mkdocs.yml` (`plugins.mkdocstrings.handlers.python.options.extensions`).
"""

from __future__ import annotations

import ast
from typing import Any

import griffe


class RedundantAliasesArePublic(griffe.Extension):
    """Mark the names a module imports as `name as name` as public."""

    def on_module_members(self, *, node: ast.AST | griffe.ObjectNode, mod: griffe.Module, **kwargs: Any) -> None:
        if not isinstance(node, ast.Module):
            return
        for statement in node.body:
            if not isinstance(statement, ast.Import | ast.ImportFrom):
                continue
            for alias in statement.names:
                if alias.asname is not None and alias.asname == alias.name and alias.name in mod.members:
                    mod.members[alias.name].public = True
