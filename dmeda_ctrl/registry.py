"""One registry mechanism for every family of named things in the toolbox.

Planners, continuous optimisers, velocity controllers, CLI commands, demo stages and
bench experiments are each a :class:`Registry`.  An entry is either the object itself or a
lazy ``"package.module:attribute"`` string that is imported on first use, so a registry can
name things that live in higher layers (or need heavy imports) without importing them::

    PLANNERS = Registry("planner")
    PLANNERS.register("astar", "dmeda_ctrl.planners.astar:AStar", aliases=("a*",))
    PLANNERS["astar"]           # -> the AStar class (imported now, cached)
    PLANNERS["a-star"]          # ConfigError: unknown planner 'a-star'; did you mean 'astar'? ...

Names are matched after :func:`normalise` (lower case, ``_`` and spaces read as ``-``).
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Generic, TypeVar, overload

from .errors import ConfigError

__all__ = ["Registry", "normalise", "resolve_entry"]

T = TypeVar("T")


def normalise(name: str) -> str:
    """Canonical spelling of a registry key: stripped, lower case, ``_``/space -> ``-``.

    Parameters
    ----------
    name : str
        A name as a user typed it.

    Returns
    -------
    str
        The normalised key.
    """
    return "-".join(str(name).strip().lower().replace("_", " ").split())


def resolve_entry(spec: str) -> Any:
    """Import ``"package.module:attribute"`` (or a bare ``"package.module"``) and return it.

    Parameters
    ----------
    spec : str
        Module path and, after a colon, an attribute (dotted for nested attributes).

    Returns
    -------
    object
        The attribute, or the module itself when no attribute is given.
    """
    module_name, sep, attr = spec.partition(":")
    if not module_name or (sep and not attr):
        raise ConfigError(f"registry entry must be 'module' or 'module:attribute', got {spec!r}")
    value: Any = importlib.import_module(module_name)
    if not sep:
        return value
    for part in attr.split("."):
        value = getattr(value, part)
    return value


class Registry(Generic[T]):
    """Named entries of one kind, with aliases, lazy loading and "did you mean" errors.

    Parameters
    ----------
    kind : str
        What the entries are (``"planner"``, ``"optimizer"``...), used in messages.
    error : type of Exception
        Raised for unknown names (default :class:`~dmeda_ctrl.errors.ConfigError`).
    normalise_names : bool
        Match names after :func:`normalise` (default True).
    """

    def __init__(self, kind: str, error: type[Exception] = ConfigError, normalise_names: bool = True) -> None:
        self.kind = kind
        self.error = error
        self._normalise = normalise_names
        self._entries: dict[str, T | str] = {}
        self._aliases: dict[str, str] = {}
        self._help: dict[str, str] = {}

    def _key(self, name: str) -> str:
        return normalise(name) if self._normalise else str(name)

    @overload
    def register(
        self, name: str, entry: T | str, *, aliases: Iterable[str] = (), help: str = "", replace: bool = False
    ) -> T | str: ...

    @overload
    def register(
        self,
        name: str,
        entry: None = None,
        *,
        aliases: Iterable[str] = (),
        help: str = "",
        replace: bool = False,
    ) -> Callable[[T], T]: ...

    def register(
        self,
        name: str,
        entry: T | str | None = None,
        *,
        aliases: Iterable[str] = (),
        help: str = "",
        replace: bool = False,
    ) -> Any:
        """Add *entry* under *name*; without *entry*, return a decorator that adds its target.

        Parameters
        ----------
        name : str
            Canonical name.
        entry : object or str, optional
            The object, or a lazy ``"module:attribute"`` (or ``"module"``) string.
        aliases : iterable of str
            Further accepted names.
        help : str
            One-line description (listed by :meth:`describe`).
        replace : bool
            Allow replacing an existing entry of the same name.

        Returns
        -------
        object or callable
            *entry*, or the decorator.
        """
        if entry is None:

            def decorator(obj: T) -> T:
                self.register(name, obj, aliases=aliases, help=help, replace=replace)
                return obj

            return decorator
        key = self._key(name)
        if not key:
            raise ConfigError(f"{self.kind} name must not be empty")
        if not replace and (key in self._entries or key in self._aliases):
            raise ConfigError(f"{self.kind} {name!r} is already registered")
        aliases = tuple(aliases)
        akeys = [self._key(alias) for alias in aliases]
        for alias, akey in zip(aliases, akeys):  # check every alias before changing anything
            if not akey:
                raise ConfigError(f"an alias of {self.kind} {name!r} is empty")
            if akey in self._entries and akey != key:
                raise ConfigError(f"alias {alias!r} of {self.kind} {name!r} is itself a {self.kind}")
            if not replace and self._aliases.get(akey, key) != key:
                raise ConfigError(
                    f"alias {alias!r} of {self.kind} {name!r} already names {self.kind} {self._aliases[akey]!r}"
                )
        self._entries[key] = entry
        self._help[key] = help
        self._aliases.update(dict.fromkeys(akeys, key))
        return entry

    def canonical(self, name: str) -> str:
        """The canonical name for *name* (an alias or any accepted spelling).

        Parameters
        ----------
        name : str
            Name or alias.

        Returns
        -------
        str
            The canonical registered name.

        Raises
        ------
        Exception
            ``self.error`` naming the valid names and the closest match.
        """
        key = self._key(name)
        key = self._aliases.get(key, key)
        if key in self._entries:
            return key
        valid = list(self._entries) + list(self._aliases)
        close = difflib.get_close_matches(key, valid, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ";"
        raise self.error(f"unknown {self.kind} {name!r}{hint} valid {self.kind}s: {', '.join(self._entries)}")

    def get(self, name: str) -> T:
        """The entry registered as *name*, importing a lazy entry on first use.

        Parameters
        ----------
        name : str
            Name or alias.

        Returns
        -------
        object
            The registered object.
        """
        key = self.canonical(name)
        entry = self._entries[key]
        if isinstance(entry, str):
            entry = resolve_entry(entry)
            self._entries[key] = entry
        return entry  # type: ignore[return-value]

    __getitem__ = get

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        key = self._key(name)
        return key in self._entries or key in self._aliases

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def names(self) -> tuple[str, ...]:
        """Canonical names in registration order.

        Returns
        -------
        tuple of str
            The names :meth:`get` accepts, aliases aside.
        """
        return tuple(self._entries)

    def aliases(self) -> dict[str, str]:
        """Alias -> canonical name.

        Returns
        -------
        dict
            Every alias with the name it stands for.
        """
        return dict(self._aliases)

    def describe(self, name: str) -> str:
        """The one-line help registered with *name*.

        Parameters
        ----------
        name : str
            Name or alias.

        Returns
        -------
        str
            The ``help=`` text of :meth:`register` (empty when none was given).
        """
        return self._help[self.canonical(name)]

    def items(self) -> list[tuple[str, T]]:
        """``(name, entry)`` pairs with lazy entries resolved.

        Returns
        -------
        list of tuple
            In registration order; a lazy entry is imported here.
        """
        return [(name, self.get(name)) for name in self._entries]

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)!r})"
