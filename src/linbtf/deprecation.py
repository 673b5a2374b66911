"""One way to retire a name: the old spelling keeps working for a while and says what replaces it.

Every rename of a public keyword or value in linbtf goes through here, so that
each warns the same way (a :class:`DeprecationWarning` naming the new
spelling, pointing at the caller) and each is listed in the README's
changelog.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings
from collections.abc import Mapping
from typing import Any

__all__ = ["renamed_keyword", "renamed_keywords", "warn_renamed", "moved_modules", "MOVED_MODULES"]


def warn_renamed(old: str, new: str, *, stacklevel: int = 3) -> None:
    """Warn that ``old`` is deprecated in favour of ``new`` (a DeprecationWarning at the caller's caller)."""
    warnings.warn(f"{old} is deprecated: use {new}", DeprecationWarning, stacklevel=stacklevel)


def renamed_keyword(deprecated: Mapping[str, Any], old: str, new: str, value: Any, where: str) -> Any:
    """The value of a keyword renamed from ``old`` to ``new``.

    Parameters
    ----------
    deprecated : mapping
        The ``**kwargs`` the function collected besides its own parameters.
    old, new : str
        The former and the current keyword.
    value
        What the caller passed as ``new`` (None when not given).
    where : str
        The function's name, for the messages.

    Returns
    -------
    ``deprecated[old]`` (with a DeprecationWarning) if the old keyword was
    used, else ``value``.

    Raises
    ------
    TypeError
        Any other unexpected keyword, or both spellings at once (as Python
        itself refuses an unknown keyword).
    """
    return renamed_keywords(deprecated, {old: (new, value)}, where, _stacklevel=5)[old]


def renamed_keywords(
    deprecated: Mapping[str, Any], renames: Mapping[str, tuple[str, Any]], where: str, *, _stacklevel: int = 4
) -> dict[str, Any]:
    """The values of several renamed keywords of one function at once.

    Parameters
    ----------
    deprecated : mapping
        The ``**kwargs`` the function collected besides its own parameters.
    renames : mapping old -> (new, value)
        Each former keyword, its current name and what the caller passed
        as the current one (None when not given).
    where : str
        The function's name, for the messages.

    Returns
    -------
    dict old -> value
        ``deprecated[old]`` (with a DeprecationWarning) where the old keyword
        was used, else the value passed as the new one.

    Raises
    ------
    TypeError
        Any other unexpected keyword, or both spellings of one at once.
    """
    unknown = sorted(set(deprecated) - set(renames))
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument(s) {unknown}")
    out = {}
    for old, (new, value) in renames.items():
        if old not in deprecated:
            out[old] = value
            continue
        if value is not None:
            raise TypeError(f"{where}() got both {new}= and its former name {old}=")
        # the warning points at the caller of the function that collected ``deprecated``
        warn_renamed(f"{where}({old}=...)", f"{new}=", stacklevel=_stacklevel)
        out[old] = deprecated[old]
    return out


#: Every module that moved: old dotted path -> new one. ``import OLD`` keeps working (the very module
#: object of NEW, with a DeprecationWarning) while the old file is gone, so that history follows the move.
MOVED_MODULES: dict[str, str] = {}


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Answers ``import OLD`` for :data:`MOVED_MODULES` with the module at its new path."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def __init__(self) -> None:
        self._specs: dict = {}  # old name -> the new module's own spec, while the import system runs

    def create_module(self, spec):
        new = MOVED_MODULES[spec.name]
        warnings.warn(f"module {spec.name} is deprecated: use {new}", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        self._specs[spec.name] = module.__spec__
        return module

    def exec_module(self, module) -> None:
        # The module is the new one, already executed; the import system registers it under the old name
        # too, after setting its __spec__ to the old name's: the module's own spec is put back.
        module.__spec__ = self._specs.pop(module.__spec__.name)


_FINDER = _MovedModuleFinder()


class _MovedModuleProxy(types.ModuleType):
    """The old path of a module whose name the parent package also gives to something else (a function)."""

    def __init__(self, old: str, new: str) -> None:
        super().__init__(old)
        self.__dict__["_new"] = new

    def __getattr__(self, name: str):
        if name.startswith("__"):  # what the import system probes (__path__, ...): a plain module's answer
            raise AttributeError(name)
        new = self.__dict__["_new"]
        warnings.warn(f"module {self.__name__} is deprecated: use {new}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(new), name)


def moved_modules(moves: Mapping[str, str], *, shadowed: bool = False) -> None:
    """Keep the old import paths of moved modules working, each with a DeprecationWarning naming the new one.

    Parameters
    ----------
    moves : mapping old dotted path -> new dotted path
        E.g. ``{"linbtf.acquisition.selection": "linbtf.acquisition.sparse.selection"}``; called by the
        package that held the old module (its ``__init__``).

    Notes
    -----
    ``import linbtf.acquisition.selection`` then returns the very module object of
    ``linbtf.acquisition.sparse.selection`` (one set of classes, one place to monkeypatch); nothing is
    loaded twice and no file stays at the old path.

    ``shadowed=True`` is for an old module whose name the package also gives to another object (the
    function ``linbtf.synth.render`` beside the former module ``linbtf.synth.render``): importing a
    submodule would set the package's attribute to the module, so the old path is instead a registered
    proxy whose attributes are the new module's (each access with the warning).
    """
    if shadowed:
        for old, new in moves.items():
            sys.modules.setdefault(old, _MovedModuleProxy(old, new))
        return
    MOVED_MODULES.update(moves)
    if _FINDER not in sys.meta_path:
        sys.meta_path.append(_FINDER)
