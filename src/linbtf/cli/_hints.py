"""Hints that lead on: what a verb cannot read, and the verb that can (``linbtf import`` for photographs, ``linbtf info`` for a model)."""

from __future__ import annotations

from pathlib import Path

from ..errors import ArgumentError, LinbtfError


def refuse_what_fit_cannot_read(path) -> None:
    """The inputs ``fit`` cannot take, with the verb that leads on: photographs, models."""
    from ..io.photographs import detect_layout
    from ..io.store import is_store

    path = Path(path)
    if path.is_dir() and not is_store(path):
        try:
            layout = detect_layout(path)
        except LinbtfError:
            return  # not photographs either: io.read's own message names what the folder is
        name = f"{path.resolve().name or 'photos'}.npz"
        which = " --object NAME" if layout == "psm" else ""
        raise ArgumentError(
            f"{path}: a folder of photographs; import them first: linbtf import {path}{which} -o "
            f"{name}, then linbtf fit {name}"
        )
    header = npz_header(path) if path.is_file() else {}
    if header.get("kind") == "model":
        raise ArgumentError(
            f"{path}: a model already (channels {', '.join(header.get('channels', []))}), not a "
            f"BTF; fit reads a BTF (linbtf info {path} describes the model)"
        )


def npz_header(path) -> dict:
    """The linbtf header of a ``.npz`` without reading its arrays; {} for anything else (or a damaged file,
    which the verb reads again and reports itself)."""
    from ..io.npz import read_header

    try:
        return read_header(path)
    except (LinbtfError, OSError):
        return {}
