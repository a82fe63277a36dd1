"""One shape for every table of named things: controllers, saturations, trajectories, arms,
integrators.

A :class:`Registry` maps a name to a spec. It reads like a ``dict`` (``name in reg``,
``reg[name]``, iteration in registration order, ``len``); :meth:`Registry.get` of a name it does
not hold raises :class:`~boundtrack.errors.UnknownNameError`, which lists the known names and
suggests the closest one; :meth:`Registry.register` adds an entry and refuses to overwrite one
unless asked to.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Generic, TypeVar, overload

from .errors import InputError, UnknownNameError

T = TypeVar("T")
D = TypeVar("D")

_MISSING = object()


class Registry(Mapping[str, T], Generic[T]):
    """Named specs of one ``kind`` ("controller", "saturation", ...), in registration order.

    ``check(name, spec)`` (optional) validates an entry before :meth:`register` stores it and
    raises :class:`~boundtrack.errors.InputError` naming what is wrong. ``hint`` is appended to
    the unknown-name message (e.g. how to add an entry).
    """

    def __init__(
        self,
        kind: str,
        entries: Iterable[tuple[str, T]] = (),
        *,
        hint: str = "",
        check: Callable[[str, T], None] | None = None,
    ) -> None:
        self.kind = kind
        self.hint = hint
        self._check = check
        self._entries: dict[str, T] = {}
        for name, spec in entries:
            self.register(name, spec)

    # -- lookup ---------------------------------------------------------------------------------

    @overload
    def get(self, name: str) -> T: ...

    @overload
    def get(self, name: str, default: D) -> T | D: ...

    def get(self, name: str, default: object = _MISSING) -> object:
        """The spec called ``name``; an unknown name raises UnknownNameError (the known names,
        and the closest one) unless a ``default`` is given, which is then returned."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):  # TypeError: an unhashable name (a TOML table, say)
            if default is not _MISSING:
                return default
            raise UnknownNameError(self.kind, str(name), self._entries, self.hint) from None

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def __contains__(self, name: object) -> bool:
        try:
            return name in self._entries
        except TypeError:
            return False

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def names(self) -> list[str]:
        """The registered names, in registration order."""
        return list(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._entries) or '(empty)'})"

    # -- changes --------------------------------------------------------------------------------

    def register(self, name: str, spec: T, *, replace: bool = False) -> T:
        """Store ``spec`` under ``name`` and return it; an existing name needs ``replace=True``."""
        if not isinstance(name, str) or not name:
            raise InputError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if name in self._entries and not replace:
            raise InputError(
                f"{self.kind} {name!r} is already registered; pass replace=True to override it"
            )
        if self._check is not None:
            self._check(name, spec)
        self._entries[name] = spec
        return spec

    def unregister(self, name: str) -> T:
        """Remove ``name`` and return its spec (an unknown name raises UnknownNameError)."""
        spec = self.get(name)
        del self._entries[name]
        return spec

    def pop(self, name: str, default: object = _MISSING) -> object:
        """:meth:`unregister`, or ``default`` when given and ``name`` is not registered."""
        if default is not _MISSING and name not in self:
            return default
        return self.unregister(name)
