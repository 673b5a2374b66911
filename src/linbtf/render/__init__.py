"""Rendering a linear model: any light and view, decoded to linear RGB.

:mod:`.directions` interpolates between measured directions (one scheme for the
browser viewer, ``linbtf export`` and the Mitsuba plugin); :mod:`.evaluate`
evaluates a :class:`~linbtf.model.LinearModel` (from its factors) or a
:class:`~linbtf.btf.Btf` there and decodes the colour model.
"""

from .directions import HemisphereInterpolator, PairInterpolator, project
from .evaluate import METHODS, evaluate, evaluate_rows, pair_interpolator, texture

__all__ = ["HemisphereInterpolator", "PairInterpolator", "project", "evaluate", "evaluate_rows", "texture",
           "pair_interpolator", "METHODS"]
