"""Exception types raised by linbtf.

Every error the library raises on purpose derives from :class:`LinbtfError`,
so callers (and the fuzzers of the I/O layer) can tell a refused input from a
bug. Each concrete type also derives from the matching built-in exception, so
``except ValueError`` keeps working.

One type for each kind of refusal: :class:`ShapeError` means shapes, sizes or
indices that disagree; values that are NaN or Inf are a
:class:`NonFiniteError`, an array of a kind the function cannot compute with a
:class:`DtypeError`, a model without the singular value spectrum a question
needs a :class:`MissingSpectrumError`, and an unknown colour model (or colour
data outside a transform's domain) a :class:`ColorError`.
"""

from __future__ import annotations

__all__ = [
    "LinbtfError",
    "ShapeError",
    "NonFiniteError",
    "DtypeError",
    "MissingSpectrumError",
    "ColorError",
    "SamplingError",
    "FormatError",
    "AcquisitionError",
    "ArgumentError",
    "RankError",
]


class LinbtfError(Exception):
    """Base class of every error linbtf raises deliberately."""


class ShapeError(LinbtfError, ValueError):
    """Array shapes, sizes or indices that do not agree with each other."""


class NonFiniteError(LinbtfError, ValueError):
    """Input values that are NaN or Inf where finite numbers are needed."""


class DtypeError(LinbtfError, TypeError, ValueError):
    """An array of a dtype the function does not compute with (e.g. strings or objects where numbers are
    needed), or a dtype option that names no supported one. Also a ``ValueError``, as the ``ShapeError``
    raised before it was."""


class MissingSpectrumError(LinbtfError, ValueError):
    """A question about a model that needs the singular value spectrum it was fitted without (e.g. the error
    of every rank of a model fitted by a truncated SVD or read from a file): pass the data instead."""


class ColorError(LinbtfError, ValueError):
    """An unknown colour model, or colour data outside the domain of a colour transform (negative, NaN, Inf)."""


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


class MissingDependencyError(LinbtfError, ImportError):
    """An optional library or program that a path needs and this machine lacks (the message gives the
    install line, e.g. ``pip install 'linbtf[view]'`` or Debian's package)."""


class ViewerError(LinbtfError, RuntimeError):
    """The browser viewer failed while a test or benchmark drove it (no frame in time, or its own error)."""


__all__ += ["MissingDependencyError", "ViewerError"]


class LinbtfWarning(UserWarning):
    """Base class of every warning linbtf issues deliberately (the CLI prints each as one line)."""


class InputRepairWarning(LinbtfWarning):
    """An input read after a repair the warning states and counts: directions within
    :data:`linbtf.io.directionfiles.HORIZON_TOLERANCE_DEG` below the horizon clamped to it, or a count line
    that disagrees with the lines that follow (read by the lines). Never silent: the message names the
    file, what was changed and how many."""


__all__ += ["LinbtfWarning", "InputRepairWarning"]
