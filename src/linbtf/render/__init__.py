"""Rendering a linear model: any light and view, decoded to linear RGB.

:mod:`.directions` interpolates between measured directions (barycentric, one
scheme for the browser viewer, ``linbtf export`` and the Mitsuba plugin);
:mod:`.angular` makes the light a smooth function per measured view (RBF with
an affine tail, chosen by leave-one-out); :mod:`.evaluate`
evaluates a :class:`~linbtf.model.LinearModel` (from its factors) or a
:class:`~linbtf.btf.Btf` there and decodes the colour model; :mod:`.transfer`
brings a basis to another capture's directions through the same weights; :mod:`.exposure`
holds the one automatic exposure of a capture (export, viewer, Relight). For Mitsuba 3
(optional): :mod:`.mitsuba` registers the ``linbtf`` BSDF, whose evaluation and
sampling are the Dr.Jit code of :mod:`.kernel` over the flat tables of
:mod:`.tables`; :mod:`.material` is the same material in NumPy.
"""

from .angular import SmoothHemisphere, SmoothPairInterpolator
from .directions import HemisphereInterpolator, PairInterpolator, pair_interpolator, project
from .evaluate import (
    METHODS,
    direction_weights,
    evaluate,
    evaluate_rows,
    record_smooth_choice,
    smooth_interpolator,
    texture,
)
from .exposure import capture_exposure
from .transfer import transfer_basis

__all__ = [
    "HemisphereInterpolator",
    "PairInterpolator",
    "SmoothHemisphere",
    "SmoothPairInterpolator",
    "project",
    "evaluate",
    "evaluate_rows",
    "texture",
    "pair_interpolator",
    "smooth_interpolator",
    "record_smooth_choice",
    "direction_weights",
    "METHODS",
    "transfer_basis",
    "capture_exposure",
]
