"""A package's public names, imported on first access (PEP 562).

The kernel and several plugins keep their ``__init__`` light: the kernel imports every
plugin package to load its plugin module whatever the command, and ``skelarm
--help`` must not pay for numba, pandas or Dask. Such a package lists each public
name with the module that defines it, and `lazy_exports` gives it the module-level
``__getattr__`` and ``__dir__`` that import the module when the name is first read.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    namespace: dict[str, Any],
    defined_in: Mapping[str, str],
    *,
    submodules: Iterable[str] = (),
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``(__getattr__, __dir__)`` pair for the package whose globals are ``namespace``.

    ``defined_in`` maps a public name to the module it is read from; a name listed in
    ``submodules`` maps to a module that is itself the value (``skelarm.kernels``). The
    first access stores the value in ``namespace``, so later ones never reach
    ``__getattr__``. ``__dir__`` lists the globals and ``namespace["__all__"]``.
    """
    package = namespace["__name__"]
    whole = frozenset(submodules)

    def __getattr__(name: str) -> Any:
        module = defined_in.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        imported = importlib.import_module(module)
        value = imported if name in whole else getattr(imported, name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(namespace.get("__all__", ())))

    return __getattr__, __dir__
