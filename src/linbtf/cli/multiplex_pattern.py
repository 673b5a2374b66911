"""``linbtf multiplex pattern``: the S-matrix illumination patterns for N lights, as a file or on standard output."""

from __future__ import annotations

import sys

import numpy as np

from ._common import check_output, emit
from ._options import add_force, positive_int


def _cmd_pattern(args) -> int:
    from ..acquisition import multiplex as mx
    from ..workflows.multiplex import pattern_summary

    if args.output:
        # .npy is binary; any other name is the text form (rows of 0/1), as the help says
        check_output(args.output, what="the patterns", force=args.force)
    M = mx.pattern_matrix(args.lights, remainder=args.remainder)
    info = pattern_summary(args.lights, remainder=args.remainder)
    lines = [
        f"{args.lights} lights: S-matrix blocks {' + '.join(map(str, info['blocks']))}",
        *(
            f"  order {b} ({c}): predicted gain {g:.3f} (signal-independent noise)"
            for b, c, g in zip(
                sorted(set(info["blocks"]), reverse=True),
                info["construction"],
                info["predicted_gain_per_block"].values(),
            )
        ),
    ]
    if args.output:
        from ..io.captures import write_patterns

        out = write_patterns(args.output, M)
        info["output"] = str(out)
        emit(info, args.json, lines + [f"wrote {out}"])
    else:
        emit(info, args.json, lines, file=sys.stderr)
        np.savetxt(sys.stdout, M, fmt="%d")
    return 0


def register(verbs) -> None:
    """Add ``multiplex pattern`` to the ``multiplex`` group."""
    pa = verbs.add_parser("pattern", help="illumination patterns for N lights (S-matrix blocks)")
    pa.add_argument("lights", type=positive_int, help="number of light sources, e.g. 198")
    pa.add_argument(
        "--remainder",
        choices=("blocks", "single"),
        default="blocks",
        help="lights beyond the largest S-matrix order: further S-matrix blocks or one at a time",
    )
    pa.add_argument("-o", "--output", help=".npy, or a text file of 0/1 rows (default: rows on stdout)")
    pa.add_argument("--json", action="store_true", help="print the summary as JSON")
    pa.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; pattern shows no progress")
    add_force(pa)
    pa.set_defaults(func=_cmd_pattern)
