"""Registration by import, for agents and perception sources alike (ManiSkill's ``register_env``,
gymnasium's entry points).

A ``Registry`` maps names to factories: a class decorated with ``register(name)``, or an entry
point ``"module:attribute"`` given to ``register_entry_point``, imported only when the name is first
looked up, so that listing names loads no network library. Looking up a name that is not there is a
``NotRegisteredError`` (a ValueError) that lists what is.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, MutableMapping
from typing import Generic, TypeVar

T = TypeVar("T")


class NotRegisteredError(KeyError, ValueError):
    """A name a registry does not hold: a ValueError for callers, a KeyError for ``Mapping.get``."""

    def __str__(self) -> str:
        return str(self.args[0])


class Registry(MutableMapping[str, T], Generic[T]):
    """Names to factories of one kind (``kind``: how errors name it, e.g. "agent"). ``register``
    refuses a name already taken; assigning to a name replaces its entry on purpose (a test's stand-in,
    ``monkeypatch.setitem``), and ``del`` removes it."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, T | str] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Class decorator: adds the class under ``name``; ValueError when the name is taken."""

        def decorate(factory: T) -> T:
            self._add(name, factory)
            return factory

        return decorate

    def register_entry_point(self, name: str, entry_point: str) -> None:
        """Adds ``"module:attribute"`` under ``name``, imported at its first lookup."""
        module, colon, attribute = entry_point.partition(":")
        if not (module and colon and attribute):
            raise ValueError(f"entry point {entry_point!r} of {self.kind} {name!r} is not 'module:attribute'")
        self._add(name, entry_point)

    def _add(self, name: str, entry: T | str) -> None:
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._entries[name] = entry

    def __getitem__(self, name: str) -> T:
        if name not in self._entries:
            raise NotRegisteredError(f"unknown {self.kind} {name!r}; registered: {', '.join(sorted(self._entries))}")
        entry = self._entries[name]
        if isinstance(entry, str):
            module, _, attribute = entry.partition(":")
            entry = self._entries[name] = getattr(importlib.import_module(module), attribute)
        return entry

    def __setitem__(self, name: str, factory: T) -> None:
        self._entries[name] = factory

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)
