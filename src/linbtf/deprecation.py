"""One way to retire a name: the old spelling keeps working for a while and says what replaces it.

Every rename of a public keyword or value in linbtf goes through here, so that
each warns the same way (a :class:`DeprecationWarning` naming the new
spelling, pointing at the caller) and each is listed in the README's
changelog.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

__all__ = ["renamed_keyword", "renamed_keywords", "warn_renamed"]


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


def renamed_keywords(deprecated: Mapping[str, Any], renames: Mapping[str, tuple[str, Any]], where: str, *,
                     _stacklevel: int = 4) -> dict[str, Any]:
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
