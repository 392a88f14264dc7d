"""A package's names imported on first use (PEP 562), so that importing the package (or one of
its Taichi-free modules) does not import the modules that need Taichi.

The names are written once, as the package's ``if TYPE_CHECKING:`` imports (which type checkers
and the API reference read as they are); ``lazy_names`` reads that block from the package's
source and imports each name from its module when it is first used."""
from __future__ import annotations

import ast
import importlib
import sys
from typing import Callable


def _checking_imports(path: str) -> dict[str, tuple[str, str | None]]:
    """{name: (module relative to the package, attribute or None for a submodule)} of the relative
    imports in the ``if TYPE_CHECKING:`` blocks of the module at ``path``."""
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read(), path)
    out = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.level == 1:
                    for alias in stmt.names:
                        name = alias.asname or alias.name
                        out[name] = ((stmt.module, alias.name) if stmt.module else (alias.name, None))
    return out


def lazy_names(package: str, init_file: str) -> tuple[Callable, Callable, list[str]]:
    """``(__getattr__, __dir__, names)`` for ``package`` (its ``__init__.py`` at ``init_file``):
    each name its ``if TYPE_CHECKING:`` block imports is imported on first use, then kept."""
    where = _checking_imports(init_file)

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, attribute = where[name]
        value = importlib.import_module(f".{module}", package)
        value = value if attribute is None else getattr(value, attribute)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__, sorted(where)
