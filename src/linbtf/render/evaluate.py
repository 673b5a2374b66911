"""A model or a BTF evaluated at any (light, view) and texel, as linear RGB.

The one evaluation that the browser viewer reproduces on the GPU, that
``linbtf export`` writes and that the Mitsuba plugin calls per wavefront:

1. the direction scheme gives measured rows and their weights for each
   (light, view): ``"smooth"`` (:class:`~linbtf.render.angular.SmoothPairInterpolator`,
   a smooth function of the light per measured view, chosen by leave-one-out
   for the model or BTF at hand), ``"interpolate"``
   (:class:`~linbtf.render.directions.PairInterpolator`, barycentric over
   the two or three nearest measured rows) or ``"nearest"``;
2. per channel, the interpolated basis row ``u = sum_a w_a U[row_a, :r]``
   (for a model; for a BTF the interpolated matrix entries) is dotted with
   the texel's coefficients ``S[:r] * V[texel, :r]``;
3. the channel values are decoded with :func:`linbtf.color.decode_rgb`.

Interpolation happens in the fitted channel space (log Y and chroma for the
default colour model): a weighted mean of log Y is a weighted geometric mean
of luminance, which keeps highlights from smearing into a linear blend of two
measured images. With ``"interpolate"`` the weights at a measured pair are
one-hot and the result is exactly the model's reconstruction of that row;
``"smooth"`` differs there by its stated ridge residual.

Units: the values are those of the data, with whatever convention it has
(a measured BTF includes the cosine foreshortening of the light); nothing is
divided out here.
"""

from __future__ import annotations

import weakref

import numpy as np

from ..basis import Basis
from ..btf import Btf
from ..color import decode_rgb
from ..errors import ShapeError
from ..model import SMOOTH_CHOICE, LinearModel
from .angular import SmoothPairInterpolator, choice_record, record_matches
from .directions import pair_interpolator

__all__ = [
    "smooth_interpolator",
    "record_smooth_choice",
    "direction_weights",
    "evaluate",
    "evaluate_rows",
    "texture",
    "METHODS",
]

#: How directions between the measured ones are treated.
METHODS = ("interpolate", "nearest", "smooth")

#: Columns of a raw BTF that choose its smoother (evenly spread texels).
_SMOOTH_COLUMNS = 4096
#: Each model's or BTF's smoother, chosen once and dropped with the object.
_SMOOTH_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def smooth_interpolator(source) -> SmoothPairInterpolator:
    """The (cached) smooth angular interpolator of a model or BTF (:mod:`linbtf.render.angular`).

    The smoother of each light set is chosen by leave-one-out on measured
    values: for a BTF up to 4,096 evenly spread columns of every channel; for
    a model the choice its fit made on its data where it recorded one
    (``meta["smooth_choice"]``, :func:`record_smooth_choice`), else its own ``U S``
    (the model's prediction of a left-out light); for a basis its ``U S``.
    Computed once per object and kept on it.
    """
    source = _source(source)
    cached = _SMOOTH_CACHE.get(source)
    if cached is not None:
        return cached
    if isinstance(source, LinearModel) and record_matches(source.sampling, source.meta.get(SMOOTH_CHOICE)):
        interp = SmoothPairInterpolator(source.sampling, record=source.meta[SMOOTH_CHOICE])
        _SMOOTH_CACHE[source] = interp
        return interp
    if isinstance(source, Basis):
        US = source.U.astype(np.float64) * source.S.astype(np.float64)

        def values(rows):
            return [US[rows]]
    elif isinstance(source, LinearModel):
        chans = [source.channels[c] for c in source.channel_names]

        def values(rows):
            return [cm.U[rows].astype(np.float64) * cm.S.astype(np.float64) for cm in chans]
    else:
        values = _btf_values(source)
    interp = SmoothPairInterpolator(source.sampling, values)
    _SMOOTH_CACHE[source] = interp
    return interp


def _btf_values(btf: Btf, channels=None):
    """``values(rows)`` of a BTF for :class:`SmoothPairInterpolator`: up to :data:`_SMOOTH_COLUMNS` evenly
    spread columns of each channel (all, or the named ones) at those rows."""
    m = btf.data.shape[2]
    cols = np.unique(np.linspace(0, m - 1, min(m, _SMOOTH_COLUMNS)).round().astype(np.int64))
    index = range(btf.data.shape[0]) if channels is None else [btf.channel_index(c) for c in channels]

    def values(rows):
        # Only the chosen columns of the view's rows are read (np.ix_), not the rows whole.
        return [np.asarray(btf.data[c][np.ix_(rows, cols)], dtype=np.float64) for c in index]

    return values


def record_smooth_choice(model: LinearModel, btf: Btf) -> LinearModel:
    """Record in ``model`` the smoothers that its one-view data choose; returns ``model``.

    A rank-r model's ``U S`` at a training light comes from a basis that was
    fitted with that light in it, so leave-one-out on it favours smoothers
    that follow single lights closely; measured at held-out lights
    (docs/guide/interpolation.md) the choice made on the data themselves
    predicts them better. This makes that choice (up to 4,096 evenly spread
    columns of each of the model's channels, in its colour model) and stores
    it in ``model.meta["smooth_choice"]`` (:func:`~.angular.choice_record`),
    which :func:`smooth_interpolator` then uses for the model and every rank
    cut from it, and which its files keep. ``linbtf fit``, ``evaluate``,
    ``view`` and :func:`linbtf.workflows.fit_file` call it after their fits.

    Only for one-view data (photographs: RTI, photometric stereo), where the
    fit's light count is small against the rank and one light set costs a
    fraction of a second; for BTFs of many views the two choices agree
    (within 0.03 dB on the synthetic BTFs of ``benchmarks/angular.py``) and
    the many light sets of some samplings would cost minutes: there nothing
    is recorded (and a record already there is removed).

    Parameters
    ----------
    model : LinearModel
        A model fitted to ``btf``: same sampling rows, its channels among the BTF's in its colour model.
    btf : Btf
        The fitted data (any colour model: converted to the model's).

    Returns
    -------
    LinearModel
        ``model``, its ``meta`` updated in place.

    Examples
    --------
    >>> import linbtf
    >>> from linbtf.sampling import Sampling, ring_directions
    >>> one_view = Sampling.tensor(ring_directions([0, 30, 60], [1, 6, 8], [0, 0, 10]), [[0, 0, 1]])
    >>> capture = linbtf.synth.material("relief", 8, sampling=one_view, rng=0)
    >>> model = linbtf.render.record_smooth_choice(linbtf.fit(capture, 4), capture)
    >>> model.meta["smooth_choice"]["light_sets"][0]["lights"]
    15
    """
    if btf.sampling.n != model.sampling.n:
        raise ShapeError(f"{btf.name!r} has {btf.sampling.n} rows, the model {model.sampling.n}: not its data")
    if len(pair_interpolator(btf.sampling).view_rows) != 1:
        model.meta.pop(SMOOTH_CHOICE, None)
        return model
    data = btf.in_color_model(model.color_model)
    values = _btf_values(data, model.channel_names)
    model.meta[SMOOTH_CHOICE] = choice_record(SmoothPairInterpolator(model.sampling, values))
    _SMOOTH_CACHE.pop(model, None)  # a smoother chosen before on U S is not the recorded one
    return model


def _source(obj, *, basis: bool = True):
    if isinstance(obj, (LinearModel, Btf)) or (basis and isinstance(obj, Basis)):
        return obj
    raise ShapeError(f"expected a LinearModel{', a Basis' if basis else ''} or a Btf, got {type(obj).__name__}")


def _rank(model: LinearModel, rank, channel: str | None = None) -> int | None:
    """Components ``channel`` uses for ``rank`` (:meth:`LinearModel.channel_ranks`: None each channel's
    own, an int at most that, or per channel); without ``channel`` the rank is only checked."""
    ranks = model.channel_ranks(rank)
    return ranks[channel] if channel is not None else None


def direction_weights(source, light, view, *, method: str = "interpolate") -> tuple[np.ndarray, np.ndarray]:
    """Measured rows and weights of (light, view) pairs under one of :data:`METHODS`.

    Parameters
    ----------
    source : LinearModel, Btf or Basis
        The smooth method's smoother is chosen for this source (cached on it).
    light, view : array_like, shape (..., 3)
    method : {"interpolate", "nearest", "smooth"}

    Returns
    -------
    rows : ndarray, shape (..., a), int64
        ``a`` = 9 (interpolate), 1 (nearest) or the smooth interpolator's width.
    weight : ndarray, shape (..., a), float64
        Summing to 1 per query.
    """
    source = _source(source)
    if method not in METHODS:
        raise ShapeError(f"method must be one of {METHODS}, got {method!r}")
    if method == "smooth":
        return smooth_interpolator(source).weights(light, view)
    interp = pair_interpolator(source.sampling)
    if method == "nearest":
        rows = interp.nearest(light, view)[..., None]
        return rows, np.ones(rows.shape, dtype=np.float64)
    return interp.weights(light, view)


def evaluate(source, light, view, texels, *, rank: int | None = None, method: str = "interpolate") -> np.ndarray:
    """Linear RGB of texels under given (light, view) directions.

    Parameters
    ----------
    source : LinearModel or Btf
        A fitted model (evaluated from its factors, never decompressed) or a
        BTF (its matrix entries interpolated).
    light, view : array_like, shape (..., 3)
        Directions in the sample frame (z = normal), broadcast against each
        other and against ``texels``.
    texels : array_like of int, shape (...)
        Column indices ``x + w * y``.
    rank : int or sequence of int, optional
        Use the first ``rank`` components of a model, or per channel (default: all of
        each channel's; channels may differ, :meth:`LinearModel.channel_ranks`).
    method : {"interpolate", "nearest", "smooth"}
        Barycentric interpolation between measured directions, the nearest
        measured pair, or the smooth angular model
        (:mod:`linbtf.render.angular`).

    Returns
    -------
    ndarray, shape (..., 3), float64
        Linear RGB (unclamped).
    """
    source = _source(source, basis=False)
    light = np.asarray(light, dtype=np.float64)
    view = np.asarray(view, dtype=np.float64)
    texels = np.asarray(texels)
    if isinstance(source, LinearModel):
        _rank(source, rank)  # refuse a bad rank before any work
    shape = np.broadcast_shapes(light.shape[:-1], view.shape[:-1], texels.shape)
    light = np.broadcast_to(light, shape + (3,)).reshape(-1, 3)
    view = np.broadcast_to(view, shape + (3,)).reshape(-1, 3)
    texels = _check_texels(source, np.broadcast_to(texels, shape).reshape(-1))
    values = np.empty((len(texels), _n_channels(source)), dtype=np.float64)
    step = 1 << 15  # the (q, 9, r) gather of basis rows stays a few tens of MB
    smooth_model = method == "smooth" and isinstance(source, LinearModel)
    if method == "smooth" and not smooth_model:
        step = max(1, (1 << 22) // smooth_interpolator(source).width)  # dense (q, a) gathers of a BTF
    for lo in range(0, len(texels), step):
        sl = slice(lo, lo + step)
        if smooth_model:
            values[sl] = _smooth_model_values(source, light[sl], view[sl], texels[sl], rank)
        else:
            rows, w = direction_weights(source, light[sl], view[sl], method=method)
            values[sl] = _channel_values(source, rows, w, texels[sl], rank)
    return _decode(source, values).reshape(shape + (3,))


def _smooth_model_values(model: LinearModel, light, view, texels: np.ndarray, rank) -> np.ndarray:
    """(q, C) channel values of a model under the smooth method: every channel's basis rows from one
    computation of the dense weights, as one (q_j, d) x (d, r) product per view (no (q, a, r) gather)."""
    names = model.channel_names
    ranks = [_rank(model, rank, name) for name in names]
    us = smooth_interpolator(model).apply([model.channels[n].U[:, :r] for n, r in zip(names, ranks)], light, view)
    out = np.empty((len(texels), len(names)))
    for c, (name, r, u) in enumerate(zip(names, ranks, us)):
        cm = model.channels[name]
        out[:, c] = np.einsum("qk,qk->q", u, cm.V[texels, :r] * cm.S[:r])
    return out


def evaluate_rows(source, rows, weight, texels, *, rank: int | None = None) -> np.ndarray:
    """Linear RGB from precomputed interpolation weights (the second half of :func:`evaluate`).

    For callers that need the weights themselves too (the Mitsuba plugin
    interpolates the light's cosine with them), so they are computed once.

    Parameters
    ----------
    source : LinearModel or Btf
    rows : array_like of int, shape (q, a)
        Sampling rows, e.g. from :meth:`PairInterpolator.weights` (a = 9) or
        :meth:`PairInterpolator.nearest` with a trailing axis (a = 1).
    weight : array_like, shape (q, a)
        Their weights.
    texels : array_like of int, shape (q,)
    rank : int, optional

    Returns
    -------
    ndarray, shape (q, 3), float64
    """
    source = _source(source, basis=False)
    rows = np.asarray(rows)
    weight = np.asarray(weight, dtype=np.float64)
    texels = _check_texels(source, texels)
    if rows.ndim != 2 or weight.shape != rows.shape or texels.shape != rows.shape[:1]:
        raise ShapeError(f"rows {rows.shape} and weight {weight.shape} must be (q, a), texels {texels.shape} (q,)")
    if rows.size and (rows.min() < 0 or rows.max() >= source.sampling.n):
        raise ShapeError(f"rows must lie in [0, {source.sampling.n}), got [{rows.min()}, {rows.max()}]")
    values = np.empty((len(texels), _n_channels(source)), dtype=np.float64)
    step = 1 << 15
    for lo in range(0, len(texels), step):
        sl = slice(lo, lo + step)
        values[sl] = _channel_values(source, rows[sl], weight[sl], texels[sl], rank)
    return _decode(source, values)


def _channels(source) -> tuple[str, ...]:
    return source.channel_names if isinstance(source, LinearModel) else tuple(source.channels)


def _n_channels(source) -> int:
    return len(_channels(source))


def _decode(source, values: np.ndarray) -> np.ndarray:
    return decode_rgb(values, source.color_model, _channels(source))


def _check_texels(source, texels) -> np.ndarray:
    texels = np.asarray(texels)
    if not np.issubdtype(texels.dtype, np.integer):
        raise ShapeError(f"texels must be integer column indices, got dtype {texels.dtype}")
    m = source.shape[0] * source.shape[1]
    if texels.size and (texels.min() < 0 or texels.max() >= m):
        raise ShapeError(f"texel indices must lie in [0, {m}), got [{texels.min()}, {texels.max()}]")
    return texels


def _channel_values(source, rows: np.ndarray, w: np.ndarray, texels: np.ndarray, rank) -> np.ndarray:
    """(q, C) channel values of texels from rows (q, a) and weights (q, a)."""
    out = np.empty((len(texels), _n_channels(source)), dtype=np.float64)
    if isinstance(source, LinearModel):
        for c, name in enumerate(source.channel_names):
            cm = source.channels[name]
            r = _rank(source, rank, name)
            u = np.einsum("qa,qak->qk", w, cm.U[rows, :r], dtype=np.float64)
            out[:, c] = np.einsum("qk,qk->q", u, cm.V[texels, :r] * cm.S[:r])
    else:
        for c in range(len(source.channels)):
            out[:, c] = np.einsum("qa,qa->q", w, source.data[c][rows, texels[:, None]])
    return out


def texture(source, light, view, *, rank: int | None = None, method: str = "interpolate") -> np.ndarray:
    """The texture of one (light, view) pair as linear RGB.

    Parameters
    ----------
    source : LinearModel or Btf
    light, view : array_like, shape (3,)
        One direction each (sample frame).
    rank : int or sequence of int, optional
        First ``rank`` components of a model, or per channel (default: all of each
        channel's; :meth:`LinearModel.channel_ranks`).
    method : {"interpolate", "nearest", "smooth"}

    Returns
    -------
    ndarray, shape (h, w, 3), float64
        Equal to :func:`evaluate` at every texel, computed as one
        interpolated basis row per channel times the coefficient matrix.
    """
    source = _source(source, basis=False)
    light = np.asarray(light, dtype=np.float64)
    view = np.asarray(view, dtype=np.float64)
    if light.shape != (3,) or view.shape != (3,):
        raise ShapeError(f"texture takes one light and one view of shape (3,), got {light.shape}, {view.shape}")
    rows, w = direction_weights(source, light[None], view[None], method=method)
    rows, w = rows[0], w[0]
    h, wd = source.shape
    if isinstance(source, LinearModel):
        channels = source.channel_names
        planes = []
        for name in channels:
            cm = source.channels[name]
            r = _rank(source, rank, name)
            u = w @ cm.U[rows, :r].astype(np.float64)
            planes.append((cm.V[:, :r] * cm.S[:r]).astype(np.float64) @ u)
    else:
        channels = source.channels
        planes = [w @ source.data[c][rows].astype(np.float64) for c in range(len(channels))]
    values = np.stack(planes, axis=-1)
    return decode_rgb(values, source.color_model, channels).reshape(h, wd, 3)
