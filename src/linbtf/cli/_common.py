"""Helpers shared by the verbs: reading a file that must hold a given kind of object, checking an output
before the work starts, and the options every verb shares (``--force``, ``--json``, ``-q``)."""

from __future__ import annotations

from .._atomic import announce
from ..errors import ArgumentError
from ..io.files import EXTENSIONS


def read_btf(path):
    """:func:`linbtf.io.files.read_btf` (a BTF, lossy negatives floored, measured ones refused), the
    floored count reported on stderr."""

    from ..io.files import read_btf as read

    obj = read(path)
    say_floored(path, obj.meta)
    return obj


def say_floored(path, meta: dict) -> None:
    """On stderr, how many negative values of a lossy input were floored at zero (``meta`` of what was read)."""
    import sys

    floored = meta.get("floored_negative_values")
    if floored:
        what = "noisy demultiplexed images" if meta.get("format") == "demultiplexed" else "lossy model"
        print(f"{path}: {floored} negative value(s) of the {what} floored at 0 (log Y = log eps)", file=sys.stderr)


def read_basis(path):
    """The :class:`~linbtf.basis.Basis` in ``path``; an `ArgumentError` if the file holds something else."""
    from .. import io
    from ..basis import Basis

    obj = io.read(path)
    if not isinstance(obj, Basis):
        raise ArgumentError(f"{path} holds a {type(obj).__name__}, not a basis")
    return obj


#: Containers as the user types them (file extensions), for messages and ``info``.
CONTAINER_NAMES = {
    "npz": ".npz",
    "zarr": ".zarr",
    "btf": ".btf",
    "images": "image set",
    "ptm": ".ptm",
    "rti": ".rti",
    "relight": "Relight folder",
}


#: The containers a verb writes a BTF or a model as: the extensions :func:`linbtf.io.write` knows.
BTF_SUFFIXES = tuple(EXTENSIONS)


def show_progress(args, stream=None) -> bool:
    """Whether a verb shows progress bars: on a terminal, unless ``-q``; never into a log or a pipe.

    A bar redraws itself in place on a terminal; written to a file it becomes one line per update (a
    200-image selection wrote 200), so stderr that is not a terminal gets no bars at all, and the verbs'
    own lines (what was written, the errors) are all a log holds. The command line sets ``args.progress``
    from this once, before the verb runs, and every verb passes that on as ``progress=``.

    Parameters
    ----------
    args : argparse.Namespace
        The verb's arguments (``quiet``, where the verb has ``-q``).
    stream : file, optional
        Where the bars go (default ``sys.stderr``, as tqdm writes them).
    """
    import sys

    stream = sys.stderr if stream is None else stream
    try:
        terminal = stream.isatty()
    except (AttributeError, ValueError):  # a closed or foreign stream: not a terminal
        terminal = False
    return terminal and not getattr(args, "quiet", False)


def outputs_complete() -> None:
    """Say that the running verb has written all its outputs: a Ctrl-C from here on is its normal end
    (``view --serve``: the server stopped), not an interruption. The command line then removes nothing
    and exits with status 0 (:mod:`linbtf.cli._supervise`; a no-op outside it)."""
    announce("outputs-complete")


def emit(summary: dict, as_json: bool, lines, file=None) -> None:
    """A verb's report: one JSON object (``--json``) or its human-readable lines."""
    import json

    if as_json:
        print(json.dumps(summary), file=file)
    else:
        for ln in lines:
            print(ln, file=file)


def _spelled(suffixes) -> str:
    """``(".npz", ".zarr", ".btf")`` as a user reads it: ".npz, .zarr or .btf"."""
    suffixes = list(suffixes)
    return suffixes[0] if len(suffixes) == 1 else f"{', '.join(suffixes[:-1])} or {suffixes[-1]}"


def check_output(
    path, *, what: str, suffixes=None, folder: bool = False, force: bool = False, option: str | None = "-o", inputs=()
):
    """Refuse an output a verb could not write, before it starts: wrong extension, missing folder, existing.

    Every verb calls this for each path it writes, first thing, so that a long fit or render never
    ends in a refusal. The rule (the README's "Command line"): the extension must be one the verb
    writes; the parent folder must exist (linbtf creates none: a typo in a folder name would otherwise
    scatter outputs); an existing output is refused unless ``force``; an output is never one of the
    verb's inputs (even with ``force``: the input would be replaced by what is read from it).

    Parameters
    ----------
    path : path-like
        The output as the user typed it.
    what : str
        What is written, as the message names it: "a model", "the error maps".
    suffixes : sequence of str, optional
        The extensions accepted, lower case with the dot (``(".npz", ".zarr")``); None: any.
    folder : bool
        The output is a folder the verb creates (or, with ``force``, writes into).
    force : bool
        ``--force`` given: an existing output of the right kind is replaced.
    option : str or None
        The option that named the path (``"-o"``, ``"--out"``); None for a positional argument.
    inputs : sequence of path-like
        The verb's input files.

    Returns
    -------
    Path

    Raises
    ------
    ArgumentError
        One line naming the option, the path and what is wrong.
    """
    import os
    from pathlib import Path

    out = Path(path)
    where = f"{option} {path}" if option else str(path)
    if str(path).strip() == "":
        raise ArgumentError(f"{where}: an empty path")
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise ArgumentError(f"{where}: {what} is written as {_spelled(suffixes)}")
    resolved = out.resolve()
    for given in inputs:
        if given is not None and Path(given).resolve() == resolved:
            raise ArgumentError(f"{where}: is also an input; write {what} to another path")
    parent = resolved.parent
    if not parent.is_dir():
        shown = out.parent if str(out.parent) not in ("", ".") else parent
        raise ArgumentError(
            f"{where}: no such folder {shown} (linbtf creates no parent folders: mkdir -p {shown})"
            if not parent.exists()
            else f"{where}: {shown} is not a folder"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ArgumentError(f"{where}: cannot write into the folder {parent} (permission denied)")
    if out.exists() or out.is_symlink():
        kind = "a folder" if out.is_dir() else "a file"
        # A store (.zarr) is a folder; any other file output must not replace a folder, nor a folder a file.
        if folder and not out.is_dir():
            raise ArgumentError(f"{where}: is a file; {what} is written into a folder")
        if not folder and out.is_dir() and out.suffix.lower() != ".zarr":
            raise ArgumentError(f"{where}: is a folder; {what} is written as a file")
        if not force:
            remedy = "--force writes into it" if folder else "--force replaces it"
            raise ArgumentError(f"{where}: {kind} of that name exists ({remedy})")
    else:
        # Created by this run: removed again if the run is interrupted (linbtf.cli._supervise).
        announce("new-output", resolved)
    return out


def fmt_value(v, spec=".4g") -> str:
    """A number for a table line, ``-`` where there is none."""
    return "-" if v is None else format(v, spec)
