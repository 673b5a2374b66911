"""The options every verb shares: argparse types, directions as people write them, --force, --json/-q, --encoding."""

from __future__ import annotations

from ..errors import ArgumentError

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
