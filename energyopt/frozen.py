"""Read-only containers, so that a value object (a study, a move) cannot be changed behind its validation.

:class:`FrozenDict` and :class:`FrozenList` are a ``dict`` and a ``list`` that refuse every change in place
(``TypeError`` saying how to make a changed copy); everything that reads a dict or a list reads them, JSON and
TOML writers included. ``copy.deepcopy`` of either gives plain, mutable containers: the way to start a changed
copy. Written here because the standard library's ``types.MappingProxyType`` cannot be deep-copied or pickled
and has no list counterpart.
"""

from __future__ import annotations

import copy
from typing import Any, NoReturn

_HOW = "it is read-only; make a changed copy (Study.with_changes, or copy.deepcopy for a plain one)"


def _refuse(self: Any, *args: Any, **kwargs: Any) -> NoReturn:
    raise TypeError(f"cannot change this {type(self).__name__}: {_HOW}")


class FrozenDict(dict):  # type: ignore[type-arg]
    """A dict that cannot be changed in place."""

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse  # type: ignore

    def __deepcopy__(self, memo: dict[int, Any]) -> dict[Any, Any]:
        return {k: copy.deepcopy(v, memo) for k, v in self.items()}

    def __copy__(self) -> dict[Any, Any]:
        return dict(self)

    def copy(self) -> dict[Any, Any]:  # type: ignore[override]
        """A plain, mutable shallow copy."""
        return dict(self)

    def __reduce__(self) -> tuple[Any, ...]:     # pickled whole (the default would set items one by one)
        return FrozenDict, (dict(self),)


class FrozenList(list):  # type: ignore[type-arg]
    """A list that cannot be changed in place."""

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _refuse  # type: ignore
    append = extend = insert = pop = remove = clear = sort = reverse = _refuse  # type: ignore

    def __deepcopy__(self, memo: dict[int, Any]) -> list[Any]:
        return [copy.deepcopy(v, memo) for v in self]

    def __copy__(self) -> list[Any]:
        return list(self)

    def copy(self) -> list[Any]:  # type: ignore[override]
        """A plain, mutable shallow copy."""
        return list(self)

    def __reduce__(self) -> tuple[Any, ...]:
        return FrozenList, (list(self),)


def freeze(value: Any) -> Any:
    """``value`` with every dict and list inside it (recursively) read-only; other values as they are."""
    if isinstance(value, (FrozenDict, FrozenList)):      # frozen through and through already (made here)
        return value
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return FrozenList(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """A plain, mutable deep copy of ``value`` (dicts and lists; other values shared)."""
    return copy.deepcopy(value)
