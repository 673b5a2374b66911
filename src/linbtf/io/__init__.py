"""Reading and writing BTFs, models and samplings.

This release has the project's own ``.npz`` format for :class:`~linbtf.btf.Btf`
and :class:`~linbtf.model.LinearModel`; :func:`read` recognises a file by its
content, not its extension. :func:`load_psm` reads the real photographs of
``shared/data/psm`` as one-view BTFs.
"""

from .npz import read, write
from .psm import load_psm, psm_objects

__all__ = ["read", "write", "load_psm", "psm_objects"]
