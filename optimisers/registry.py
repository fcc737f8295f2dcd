"""Search methods by name: one registry that rejects collisions and lists the choices.

A method registers a factory ``factory(dim, *, x0, seed, budget, **options) -> Optimiser``
(usually the :class:`~optimisers.base.Optimiser` subclass itself). A method whose module needs an
optional dependency registers *lazily*: :func:`register_lazy` declares the name, the module that
registers it when imported and the packages it needs, so that ``import optimisers`` stays light
and a missing extra is reported with the command that installs it::

    register_lazy("ppo", "optimisers.rl", requires=("stable_baselines3", "torch"),
                  install='pip install -e ".[rl]"')
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Factory = Callable[..., Any]


@dataclass(frozen=True)
class _Lazy:
    """A name declared now, registered by ``module`` when it is imported."""

    module: str
    requires: tuple[str, ...]
    install: str


def _is_installed(package: str) -> bool:
    """True when ``package`` (an importable top-level name) can be imported."""
    return importlib.util.find_spec(package) is not None


def _check_name(name: object) -> str:
    if not isinstance(name, str) or not name.strip() or name != name.strip():
        raise ValueError(
            f"an optimiser name must be a non-empty string without surrounding spaces, got {name!r}"
        )
    return name


class Registry:
    """Names -> factories. Names are unique: registering a taken name is a ``ValueError``."""

    def __init__(self) -> None:
        self._factories: dict[str, Factory] = {}
        self._lazy: dict[str, _Lazy] = {}
        self._importing: set[str] = set()

    def register(self, name: str, factory: Factory) -> Factory:
        """Register ``factory`` under ``name`` and return it.

        Raises ``ValueError`` if ``name`` is taken, or declared lazily for another module.
        """
        _check_name(name)
        if not callable(factory):
            raise ValueError(f"the factory of optimiser {name!r} must be callable, got {factory!r}")
        if name in self._factories:
            owner = self._factories[name]
            raise ValueError(
                f"optimiser name {name!r} is already registered (by "
                f"{getattr(owner, '__module__', '?')}.{getattr(owner, '__qualname__', owner)!s}); "
                f"choose another name"
            )
        lazy = self._lazy.get(name)
        if lazy is not None and not (
            lazy.module in self._importing or getattr(factory, "__module__", None) == lazy.module
        ):
            raise ValueError(
                f"optimiser name {name!r} is reserved for module {lazy.module!r}; "
                f"choose another name"
            )
        self._factories[name] = factory
        self._lazy.pop(name, None)
        return factory

    def register_lazy(
        self, name: str, module: str, *, requires: tuple[str, ...] = (), install: str = ""
    ) -> None:
        """Declare ``name``, registered by importing ``module`` on first :meth:`get`.

        ``requires``: top-level packages the module needs; when one is missing, :meth:`get`
        raises ``ImportError`` with ``install`` (the command that installs them).
        """
        _check_name(name)
        if name in self._factories or name in self._lazy:
            raise ValueError(f"optimiser name {name!r} is already registered; choose another name")
        self._lazy[name] = _Lazy(module=module, requires=tuple(requires), install=install)

    def get(self, name: str) -> Factory:
        """The factory registered under ``name``.

        Raises ``ValueError`` for an unknown name (listing the available ones) and
        ``ImportError`` when a lazily declared method misses an optional dependency.
        """
        if isinstance(name, str) and name in self._factories:
            return self._factories[name]
        lazy = self._lazy.get(name) if isinstance(name, str) else None
        if lazy is None:
            raise ValueError(
                f"unknown optimiser {name!r}; available: {', '.join(self.available())}"
            )
        missing = [package for package in lazy.requires if not _is_installed(package)]
        if missing:
            hint = f"; install with: {lazy.install}" if lazy.install else ""
            raise ImportError(
                f"optimiser {name!r} needs {', '.join(missing)}, which "
                f"{'is' if len(missing) == 1 else 'are'} not installed{hint}"
            )
        self._importing.add(lazy.module)
        try:
            importlib.import_module(lazy.module)
        except ImportError as exc:
            raise ImportError(
                f"optimiser {name!r} is provided by module {lazy.module!r}, which could not be "
                f"imported: {exc}"
            ) from exc
        finally:
            self._importing.discard(lazy.module)
        if name not in self._factories:
            raise ImportError(
                f"module {lazy.module!r} was imported but did not register optimiser {name!r}"
            )
        return self._factories[name]

    def available(self) -> tuple[str, ...]:
        """All names, registered or declared lazily, sorted."""
        return tuple(sorted(set(self._factories) | set(self._lazy)))


REGISTRY = Registry()
"""The registry behind :func:`register`, :func:`get`, :func:`available` and ``minimize``."""


def register(name: str, factory: Factory) -> Factory:
    """Register ``factory`` under ``name`` in the package registry (:meth:`Registry.register`)."""
    return REGISTRY.register(name, factory)


def register_lazy(
    name: str, module: str, *, requires: tuple[str, ...] = (), install: str = ""
) -> None:
    """Declare ``name`` as provided by ``module`` (see :meth:`Registry.register_lazy`)."""
    REGISTRY.register_lazy(name, module, requires=requires, install=install)


def get(name: str) -> Factory:
    """The factory registered under ``name`` (see :meth:`Registry.get`)."""
    return REGISTRY.get(name)


def available() -> tuple[str, ...]:
    """The names of all search methods, sorted."""
    return REGISTRY.available()
