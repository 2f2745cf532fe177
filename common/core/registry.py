"""The names of every plain choice the project offers, and :class:`Table`, the behaviours
of one kind by name (this module imports nothing, so a parser does not pay for the math).

Choices that are behaviours — an arm law, a base model, a fault model, a sensing mode —
are objects registered in a :class:`Table` of their kind, and every reader takes their
names from it: ``common.control.laws.TABLE``, ``common.base.TABLE``,
``common.net.faults.TABLE`` and ``common.perception.sensing.TABLE`` (their modules import
no math at module level, so a parser that reads the names does not pay for it). A table
loads what installed packages add to its entry-point group when it is first asked,
never at import.
"""

from __future__ import annotations

__all__ = [
    "CLOCKS",
    "GRADIENTS",
    "JOINT_LIMITS",
    "KERNELS",
    "NETWORK_MODES",
    "SCHEMES",
    "TERMINATIONS",
    "VARIANTS",
    "Table",
]

SCHEMES = ("offline", "online")
TERMINATIONS = ("fixed", "adaptive")
KERNELS = ("auto", "numpy", "compiled")
VARIANTS = ("thesis", "improved")
JOINT_LIMITS = ("none", "clamp", "barrier", "qp")
NETWORK_MODES = ("centralized", "decentralized")
CLOCKS = ("sim", "wall")
GRADIENTS = ("exact", "finite-difference")


_INSTALLED: dict = {}  # sys.path -> the installed packages' entry points, read once


def _installed():
    """Every installed package's entry points (``importlib.metadata.entry_points()``),
    read once per ``sys.path``: each read scans every distribution's metadata (about
    20 ms here), and a process asks the tables' eight groups."""
    import sys
    from importlib.metadata import entry_points

    key = tuple(sys.path)
    if key not in _INSTALLED:
        _INSTALLED.clear()
        _INSTALLED[key] = entry_points()
    return _INSTALLED[key]


class Table:
    """The behaviours of one kind, each an object registered under its ``name``.

    An entry is an instance of ``base`` (a class given to :meth:`register` is
    instantiated); its class attributes ``name`` (the choice users type) and ``order``
    (where it is listed, then by name) are read, and ``params``: its own parameters,
    ``{key: Field}`` (:class:`~common.core.fields.Field`), which the scenario holds in the
    entry's section ``[SECTION.NAME]`` (the table's ``section``; an entry with a
    ``section`` attribute of its own names its whole section). Packages outside the
    project add entries through the entry-point group ``group`` (:meth:`load_plugins`);
    ``lazy`` names the project's own entries that live above the table's package
    (``{name: "module:attribute"}``), imported when the table is first asked, as a
    plug-in's are.

    Args:
        kind: what an entry is, for messages ("arm law").
        key: the scenario key or option that chooses one, for messages.
        base: the class every entry is an instance of.
        group: the entry-point group of third-party entries, or None.
        section: where the entries' parameters live in a scenario, or None.
        lazy: the project's entries imported on first use.
        classes: an entry is a subclass of ``base`` itself (kept, not instantiated: a
            behaviour built from its parameters, such as an objective).
    """

    def __init__(self, kind: str, key: str, base: type, group: str | None = None,
                 section: str | None = None, lazy: dict | None = None,
                 classes: bool = False):  # fmt: skip
        self.kind, self.key, self.base, self.group = kind, key, base, group
        self.section, self.lazy, self.classes = section, dict(lazy or {}), classes
        self._entries: dict = {}
        self._plugins_loaded = group is None and not self.lazy

    @property
    def entries(self) -> dict:
        """``{name: entry}``: the project's entries and, from the first time the table is
        asked, what installed packages offer (:meth:`load_plugins`) — never at import."""
        if not self._plugins_loaded:
            self.load_plugins(again=False)
        return self._entries

    def section_of(self, name: str) -> str:
        """The scenario section that holds the parameters of the entry ``name``."""
        own = getattr(self.get(name), "section", None)
        return own or f"{self.section}.{name}"

    def sections(self) -> dict:
        """``{dotted section: {key: Field}}`` of every entry that has parameters."""
        return {self.section_of(n): dict(e.params) for n, e in self.items()
                if getattr(e, "params", None)}  # fmt: skip

    def register(self, entry):
        """Add ``entry`` (an instance of ``base``, or a subclass: instantiated) under its
        ``name``; returns what it was given, so it serves as a class decorator.

        Raises:
            TypeError: not an instance or subclass of ``base`` with a name.
            ValueError: another class is registered under that name already.
        """
        if self.classes:
            obj = entry
            ok = isinstance(entry, type) and issubclass(entry, self.base)
        else:
            obj = entry() if isinstance(entry, type) else entry
            ok = isinstance(obj, self.base)
        if not ok or not getattr(obj, "name", ""):
            what = "subclass" if self.classes else "instance"
            raise TypeError(f"{entry!r} is not a {self.base.__name__} {what} with a name")
        old = self._entries.get(obj.name)
        same = old is obj if self.classes else type(old) is type(obj)
        if old is not None and not same:
            raise ValueError(f"a {self.kind} named {obj.name!r} is registered already")
        self._entries[obj.name] = obj
        return entry

    def names(self) -> tuple[str, ...]:
        """The registered names, by ``order`` then name."""
        e = self.entries
        return tuple(sorted(e, key=lambda n: (getattr(e[n], "order", 100), n)))

    def get(self, name: str):
        """The entry registered as ``name``.

        Raises:
            ConfigError: none is; the message names the choices.
        """
        try:
            return self.entries[name]
        except (KeyError, TypeError):
            from common.core.errors import ConfigError

            raise ConfigError(
                f"{self.key} must be one of {', '.join(self.names())}; got {name!r}"
            ) from None

    def __getitem__(self, name: str):
        return self.get(name)

    def items(self):
        return [(n, self.entries[n]) for n in self.names()]

    def __contains__(self, name) -> bool:
        return name in self.entries

    def __iter__(self):
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.entries)

    def load_plugins(self, again: bool = True) -> None:
        """Register what installed packages offer in the entry-point group; one that fails
        to load is reported on stderr and left out (a third party's bug must not stop the
        project's own entries). The table calls it when it is first asked (``again``
        false: the installed packages' entry points as read once for every table, while
        ``sys.path`` is the same); calling it looks again (a package installed since)."""
        self._plugins_loaded = True  # before loading: an entry's import may ask the table
        if again:
            _INSTALLED.clear()
        import sys
        from importlib import import_module

        for ref in self.lazy.values():  # the project's own: an error here is a bug, raised
            module, attr = ref.split(":")
            self.register(getattr(import_module(module), attr))
        if self.group is None:
            return
        for ep in _installed().select(group=self.group):
            try:
                self.register(ep.load())
            except Exception as exc:
                print(f"rendezvous: the {self.kind} {ep.name!r} ({ep.value}) could not be "
                      f"loaded: {type(exc).__name__}: {exc}", file=sys.stderr)  # fmt: skip
