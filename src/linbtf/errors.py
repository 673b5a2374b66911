"""Exception types raised by linbtf.

Every error the library raises on purpose derives from :class:`LinbtfError`,
so callers (and the fuzzers of the I/O layer) can tell a refused input from a
bug. Each concrete type also derives from the matching built-in exception, so
``except ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = ["LinbtfError", "ShapeError", "ColorError", "SamplingError", "FormatError", "AcquisitionError",
           "ArgumentError", "RankError"]


class LinbtfError(Exception):
    """Base class of every error linbtf raises deliberately."""


class ShapeError(LinbtfError, ValueError):
    """Array shapes, sizes or indices that do not agree with each other."""


class ColorError(LinbtfError, ValueError):
    """Colour data outside the domain of a colour transform (negative, NaN, Inf)."""


class SamplingError(LinbtfError, ValueError):
    """An invalid list of light/view directions."""


class FormatError(LinbtfError, ValueError):
    """A file that is not, or no longer, what it claims to be."""


class AcquisitionError(LinbtfError, ValueError):
    """An acquisition that cannot be planned or inverted: no S-matrix of the asked order, a singular
    pattern matrix, captures that hold NaN/Inf or saturated pixels where none are allowed."""


class ArgumentError(LinbtfError, ValueError):
    """An option outside its allowed values or range (the message names the argument and the range)."""


class RankError(ArgumentError, ShapeError):
    """A rank k outside [1, min(n, m)] for the matrix it is asked of."""


class BackendError(ArgumentError):
    """An array backend that is unknown, not installed or has no device here (``backend=``)."""


__all__ += ["BackendError"]
