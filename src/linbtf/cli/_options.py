"""The options every verb shares: argparse types, directions as people write them, --force, --json/-q, --encoding."""

from __future__ import annotations

from ..errors import ArgumentError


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


def rank_spec(text: str) -> int | tuple[int, ...]:
    """``--rank K`` (every channel) or ``K1/K2/K3`` (each channel its own, in channel order: ubo2014's
    log Y, U/Y, V/Y), each >= 1: the one spelling of a rank on every verb
    (:func:`linbtf.model.channel_ranks` reads either)."""
    import argparse

    parts = [q.strip() for q in str(text).split("/")]
    try:
        ks = [positive_int(q) for q in parts]
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(
            f"rank {text.strip()!r}: {exc} (a rank is K, or K1/K2/K3 per channel)"
        ) from None
    return ks[0] if len(ks) == 1 else tuple(ks)


rank_spec.__name__ = "rank"  # argparse names the type in its message


def rank_top(spec: int | tuple[int, ...]) -> int:
    """The largest rank of a :func:`rank_spec`: what a fit is run at before it is cut per channel."""
    return max(spec) if isinstance(spec, tuple) else spec


def rank_list(text: str) -> list[int | tuple[int, ...]]:
    """``--rank``: one :func:`rank_spec` or several, comma separated, each once, in increasing order
    of their largest rank (``9,21/1/1``)."""
    out: list[int | tuple[int, ...]] = []
    for part in str(text).split(","):
        spec = rank_spec(part)
        if spec not in out:
            out.append(spec)
    return sorted(out, key=lambda k: (rank_top(k), isinstance(k, tuple), k if isinstance(k, tuple) else ()))


def parse_resolution(text: str) -> tuple[int, int]:
    """``--resolution W`` or ``W,H`` (``WxH``) in pixels."""
    try:
        parts = [int(x) for x in text.lower().replace("x", ",").split(",")]
    except ValueError:
        raise ArgumentError(f"--resolution takes W or W,H in pixels, got {text!r}") from None
    if len(parts) not in (1, 2) or min(parts) < 1:
        raise ArgumentError(f"--resolution takes W or W,H with positive sizes, got {text!r}")
    return (parts[0], parts[-1])
