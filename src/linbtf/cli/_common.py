"""Helpers shared by the verbs: reading a file that must hold a given kind of object."""

from __future__ import annotations

from ..errors import LinbtfError


def read_btf(path):
    """The :class:`~linbtf.btf.Btf` in ``path``; a `LinbtfError` if the file holds something else."""
    from .. import io
    from ..btf import Btf

    obj = io.read(path)
    if not isinstance(obj, Btf):
        raise LinbtfError(f"{path} holds a {type(obj).__name__}, not a BTF")
    return obj


def read_basis(path):
    """The :class:`~linbtf.basis.Basis` in ``path``; a `LinbtfError` if the file holds something else."""
    from .. import io
    from ..basis import Basis

    obj = io.read(path)
    if not isinstance(obj, Basis):
        raise LinbtfError(f"{path} holds a {type(obj).__name__}, not a basis")
    return obj