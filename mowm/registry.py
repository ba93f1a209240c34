"""A tiny typed registry: ``register(name)`` decorates, ``get(name)`` looks up, ``names()``;
and the one plugin mechanism of the package: a family's members register themselves when their
module is imported, and :func:`import_plugins` imports the modules a family lists (the CLI's
commands, the benchmarks, the policies) or, for a package of variants (the fusions), every
module in it (:func:`package_modules`). A listed module that does not exist is an error, never
a silent skip."""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterable
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """Named variants of one family (policies, fusion variants, datasets...)."""

    def __init__(self, family: str):
        self.family = family
        self._items: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        def deco(obj: T) -> T:
            if name in self._items:
                raise KeyError(f"{self.family} {name!r} is already registered")
            self._items[name] = obj
            return obj

        return deco

    def get(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            known = ", ".join(self.names())
            raise KeyError(f"unknown {self.family} {name!r}; known: {known}") from None

    def names(self) -> list[str]:
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items


def package_modules(package: str, path: Iterable[str]) -> list[str]:
    """The modules of the package ``package`` (its ``__path__`` is ``path``), by file name."""
    return [f"{package}.{m.name}" for m in sorted(pkgutil.iter_modules(list(path)),
                                                  key=lambda m: m.name)]


def import_plugins(modules: Iterable[str], family: str) -> None:
    """Import ``modules`` (each registers its members of ``family``).

    Raises:
        ImportError: naming the module and the family when a listed module does not exist
            (a missing dependency of an existing module propagates as itself).
    """
    for name in modules:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
            raise ImportError(f"{family} module {name!r} is listed but does not exist") from None
