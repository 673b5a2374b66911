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

__all__ = ["renamed_keyword", "warn_renamed"]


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
    unknown = sorted(set(deprecated) - {old})
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument(s) {unknown}")
    if old not in deprecated:
        return value
    if value is not None:
        raise TypeError(f"{where}() got both {new}= and its former name {old}=")
    warn_renamed(f"{where}({old}=...)", f"{new}=", stacklevel=4)
    return deprecated[old]
