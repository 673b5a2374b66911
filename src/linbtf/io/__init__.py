"""Reading and writing BTFs, models and samplings.

This release has the project's own ``.npz`` format for :class:`~linbtf.btf.Btf`
and :class:`~linbtf.model.LinearModel`; :func:`read` recognises a file by its
content, not its extension.
"""

from .npz import read, write

__all__ = ["read", "write"]
