"""Lazy package exports: a package names its public objects and loads each on first use."""

from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, str]):
    """``__getattr__`` and ``__dir__`` for ``package`` that import ``exports`` on first use.

    ``exports`` maps a public name to the module (relative to ``package``) that defines it.
    Names not listed load as sub-modules (``powerassist.systems.arm``); anything else is an
    ``AttributeError`` naming the package.
    """
    module = importlib.import_module(package)

    def __getattr__(name: str):
        where = exports.get(name)
        if where is None:
            try:
                return importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as err:
                if err.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f"{package}.{where}"), name)
        setattr(module, name, value)  # later look-ups skip __getattr__
        return value

    def __dir__():
        return sorted(set(vars(module)) | set(exports))

    return __getattr__, __dir__
