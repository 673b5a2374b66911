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

#: The options whose values are directions (``THETA,PHI`` or ``X,Y,Z``), in every verb that has them. Their
#: values may begin with a minus sign (``--light -0.1,0.2,0.97``, ``--view -30,0``), which argparse would take
#: for an option: :func:`join_direction_values` hands them over as ``--light=-0.1,...`` first.
DIRECTION_OPTIONS = ("--light", "--view")


def join_direction_values(argv):
    """``argv`` with every ``OPTION VALUE`` of :data:`DIRECTION_OPTIONS` whose VALUE starts with a minus
    sign and a digit written as ``OPTION=VALUE``, so argparse reads it as the option's value.

    argparse takes a token starting with ``-`` for an option unless it is a single negative number, so
    ``-0.1,0.2,0.97`` and ``-30,0`` would fail with "expected one argument"; ``--light=-0.1,0.2,0.97``
    always worked. Only a value that cannot be an option (``-`` followed by a digit or ``.digit``) is
    joined, and nothing after ``--``.
    """
    import re

    argv = list(argv)
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        if token == "--":
            out += argv[i:]
            break
        if token in DIRECTION_OPTIONS and i + 1 < len(argv) and re.match(r"-\.?\d", argv[i + 1]):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def parse_direction(text: str, what: str, *, index: bool = True):
    """A direction option as the user types it: ``INDEX``, ``THETA,PHI`` (degrees) or ``X,Y,Z``.

    The one direction parser of the CLI (``import --view``, ``export --light/--view``, ``render
    --light/--view``). The rule: a direction lies in the closed upper hemisphere of the sample frame
    (z >= 0, the horizon included, as :class:`~linbtf.sampling.Sampling` and clamped measured lights
    have it). ``THETA,PHI``: the polar angle from the normal and the azimuth from +x towards +y, degrees,
    with ``-90 <= THETA <= 90``; a negative THETA is the direction mirrored through the normal,
    ``(-THETA, PHI + 180)``, as gonioreflectometers write angles in the plane of incidence. ``X,Y,Z``:
    any non-zero vector with ``Z >= 0``, normalised.

    Returns
    -------
    int or ndarray, shape (3,)
        The index (where ``index`` allows one), or a unit vector in the
        sample frame (z = normal).

    Raises
    ------
    ArgumentError
        Anything else; the message names the option and the rule.
    """
    import numpy as np

    from ..sampling import spherical_to_cartesian

    parts = [p for p in str(text).replace(" ", ",").split(",") if p]
    if index and len(parts) == 1:
        try:
            return int(parts[0])
        except ValueError:
            raise ArgumentError(f"{what} {text!r}: an index is an integer") from None
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ArgumentError(
            f"{what} {text!r}: expected {'INDEX, ' if index else ''}THETA,PHI in degrees or X,Y,Z"
        ) from None
    if len(vals) == 2 and all(np.isfinite(vals)):
        if not -90 <= vals[0] <= 90:
            raise ArgumentError(f"{what} {text!r}: theta must lie in [-90, 90] degrees (the upper hemisphere)")
        theta, phi = np.deg2rad(vals)
        v = np.asarray(spherical_to_cartesian(theta, phi), dtype=np.float64).reshape(3)
        if abs(vals[0]) == 90:
            v[2] = 0.0  # cos(pi / 2) is 6e-17, not 0: theta = 90 is the horizon itself
        return v
    if len(vals) == 3 and all(np.isfinite(vals)) and np.linalg.norm(vals) > 0:
        if vals[2] < 0:
            raise ArgumentError(f"{what} {text!r}: Z must not be negative (the upper hemisphere, z = normal)")
        v = np.asarray(vals, dtype=np.float64)
        return v / np.linalg.norm(v)
    raise ArgumentError(
        f"{what} {text!r}: expected {'INDEX, ' if index else ''}THETA,PHI in degrees or X,Y,Z (not all zero)"
    )


def add_encoding_option(parser, *inputs: str) -> None:
    """``--encoding`` on a verb that may read an image set; ``inputs``: the dests of its file arguments.

    The CLI's entry applies it to every image set the verb reads (:func:`linbtf.io.imagesets.default_encoding`)
    and refuses it where none of ``inputs`` is an image set (an option that does not apply is refused,
    not ignored).
    """
    from ..io.imagesets import ENCODING_CHOICES

    parser.add_argument(
        "--encoding",
        choices=ENCODING_CHOICES,
        help="how an image set's (folder or zip of images) 8-bit images are decoded: srgb "
        "(default: the standard curve of JPEG/PNG files without a profile, as the Bonn database "
        "publishes them), gamma2.2 (a pure power, as other BTF tools read them: darker in the "
        "shadows, 28%% at code 32, within 2.5%% above mid grey), or linear (codes / max)",
    )
    parser.set_defaults(encoding_inputs=inputs)


def image_set_encoding(args):
    """The context a verb runs in: ``--encoding`` for its image sets (a no-op without the option).

    Raises
    ------
    ArgumentError
        ``--encoding`` given where none of the verb's inputs is an image set.
    """
    import contextlib

    from ..io.imagesets import default_encoding, is_image_set

    encoding, inputs = getattr(args, "encoding", None), getattr(args, "encoding_inputs", None)
    if encoding is None or inputs is None:
        return contextlib.nullcontext()
    paths = []
    for dest in inputs:
        value = getattr(args, dest, None)
        paths += [] if value is None else [value] if isinstance(value, str) else list(value)
    if not any(is_image_set(p) for p in paths):
        raise ArgumentError(
            f"--encoding applies to image sets (folders or zips of images), and "
            f"{', '.join(map(str, paths)) or 'no input'} is none"
        )
    return default_encoding(encoding)


def _int_at_least(low: int, what: str):
    """An argparse type: an integer >= ``low``; anything else exits 2 with one line."""
    import argparse

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} {what}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


#: An integer >= 1 (a count, a size, a rank).
positive_int = _int_at_least(1, "must be at least 1")
#: An integer >= 0 (a seed, an index).
non_negative_int = _int_at_least(0, "must not be negative")


def renamed_option(parser, old: str, new: str, **kwargs) -> None:
    """Keep ``old`` working for scripts written before it was renamed ``new`` (hidden from --help; a note)."""
    import argparse
    import sys

    class Renamed(argparse.Action):
        def __call__(self, p, namespace, values, option_string=None):
            print(f"linbtf: {old} is now called {new}", file=sys.stderr)
            setattr(namespace, self.dest, values)

    parser.add_argument(old, dest=new.lstrip("-").replace("-", "_"), action=Renamed, help=argparse.SUPPRESS, **kwargs)


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (an exposure, a tolerance); anything else exits 2 with one line."""
    import argparse
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
    return value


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


#: The one overwrite rule, in the words of every verb's ``--force`` help. Refusing is the default because
#: a verb's output is often minutes or hours of work (a fit, a demo, a plan) and a mistyped ``-o`` would
#: replace it silently; the check runs before the work, so a refusal costs nothing.
FORCE_HELP = (
    "replace an existing output file, or write into an existing output folder (default: an existing "
    "output is refused before any work starts; a missing parent folder is always refused)"
)


def add_force(parser) -> None:
    """The ``--force`` option of a verb that writes (:data:`FORCE_HELP`)."""
    parser.add_argument("--force", action="store_true", help=FORCE_HELP)


def add_report_options(
    parser,
    *,
    json_help: str = "print the result as JSON (one object on stdout)",
    quiet_help: str = "no progress bars and no notes on stderr (the report on stdout stays)",
) -> None:
    """``--json`` and ``-q/--quiet``, where a verb has neither yet."""
    parser.add_argument("--json", action="store_true", help=json_help)
    parser.add_argument("-q", "--quiet", action="store_true", help=quiet_help)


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
