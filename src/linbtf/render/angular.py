"""A continuous angular model: measured rows as a smooth function of the light direction.

A fitted model is defined at the measured (light, view) pairs only. Between and
beyond them, :mod:`.directions` blends the two or three nearest rows
(barycentric); this module fits, per measured view, a smooth function of the
light direction to that view's rows instead, and evaluates it anywhere on the
hemisphere. Both are *linear smoothers*: the value at a query light is a fixed
linear combination of the measured rows, ``f(l) = sum_i w_i(l) F[i]``, so the
same weights serve an eigen-ABRDF column of U, a raw BTF row, the browser
viewer and the Mitsuba plugin.

The smoother (per light set of ``d`` unit directions ``x_i``)
-------------------------------------------------------------
A Gaussian radial basis function of the chord distance with an affine tail,
fitted with ridge regularisation (the RBF interpolant of Wahba's smoothing
splines, Wendland 2005, ch. 8):

.. math::

   f(l) = \\sum_i \\alpha_i \\exp\\left(-\\frac{|l - x_i|^2}{2 \\sigma^2}\\right)
          + \\beta_0 + \\beta^T l,
   \\qquad
   \\begin{pmatrix} K + \\lambda I & P \\\\ P^T & 0 \\end{pmatrix}
   \\begin{pmatrix} \\alpha \\\\ \\beta \\end{pmatrix} =
   \\begin{pmatrix} F \\\\ 0 \\end{pmatrix},

with ``K_ij`` the kernel between measured directions and ``P = [1, x_i^T]``
(d x 4). Why these parts:

- the affine tail is reproduced exactly for every ``lambda`` (the side
  condition ``P^T alpha = 0``): a Lambertian surface without shadows,
  ``rho max(0, n . l)`` on the lit side, is affine in ``l``, so a Lambertian
  basis is recovered exactly (tested);
- away from the measured directions the Gaussian part decays and the
  affine tail remains: beyond the hull of the lights the function continues
  with the data's affine trend, bounded on the hemisphere, never ringing
  (tested against a stated factor);
- ``lambda > 0`` smooths: at a measured direction the value differs from
  the row by the ridge residual ``lambda alpha_i`` (zero as ``lambda -> 0``).

The width ``sigma`` and ``lambda`` -- or the barycentric blend of
:mod:`.directions` itself, each left-out light predicted from a triangulation
of the others -- are chosen from the data by leave-one-out cross-validation, in closed form for a linear smoother: with the hat matrix
``H`` (fitted values ``H F``), the leave-one-out residual of row ``i`` is
``(F - H F)_i / (1 - H_ii)`` (Wahba 1990, Thm. 4.2.1). For a model the rows
are ``U S`` (the residual of ``U`` weighted by the singular values, so the
criterion is the squared error of the model's prediction of a left-out light,
summed over channels and views); for a raw BTF, its rows. The grid
(:data:`SIGMAS` x :data:`LAMBDAS`) is fixed and stated, the choice is
recorded (:attr:`SmoothHemisphere.sigma`, :attr:`SmoothHemisphere.lam`).

A light set with fewer than :data:`MIN_LIGHTS` directions (too few to fit the
tail and leave one out) keeps barycentric weights.

Views are interpolated as in :mod:`.directions` (barycentric over the
sampling's distinct views): the smooth part is the light, which is what
photographs (one view) and the dense light domes vary.

References
----------
.. [1] G. Wahba, "Spline Models for Observational Data", SIAM 1990.
.. [2] H. Wendland, "Scattered Data Approximation", Cambridge 2005.
.. [3] F. Ponchio, M. Corsini, R. Scopigno, "A compact representation of
   relightable images for the web", Web3D 2018 (PCA + RBF, the Relight format).
"""

from __future__ import annotations

import numpy as np

from ..errors import SamplingError
from ..sampling import Sampling
from .directions import HemisphereInterpolator, PairInterpolator, pair_interpolator

__all__ = ["SIGMAS", "LAMBDAS", "MIN_LIGHTS", "SmoothHemisphere", "SmoothPairInterpolator", "loo_error"]

#: Kernel widths tried (chord distance; 0.25 is about 14 degrees between directions).
SIGMAS = (0.12, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0)
#: Ridge weights tried (the kernel matrix has a unit diagonal, so these are relative to it).
LAMBDAS = (1e-3, 1e-2, 1e-1, 1.0)
#: Fewest lights of a view for the smooth fit: the affine tail (4) plus one left out.
MIN_LIGHTS = 6


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise SamplingError(f"directions must have shape (..., 3), got {v.shape}")
    if not np.isfinite(v).all():
        raise SamplingError("directions hold NaN or Inf")
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if (norm == 0).any():
        raise SamplingError("a direction of length zero")
    return v / norm


def _kernel(a: np.ndarray, b: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian of the chord distance between unit vectors: ``exp(-|a - b|^2 / (2 sigma^2))``."""
    chord2 = np.maximum(2.0 - 2.0 * (a @ b.T), 0.0)
    return np.exp(-chord2 / (2.0 * sigma * sigma))


def _tail(x: np.ndarray) -> np.ndarray:
    """The affine tail ``[1, x, y, z]`` (q, 4)."""
    return np.column_stack([np.ones(len(x)), x])


def _cardinal(x: np.ndarray, sigma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """``G`` ((d + 4) x d) with weights ``[k(l), p(l)] @ G``, and the hat matrix ``H`` (d x d)."""
    d = len(x)
    K = _kernel(x, x, sigma)
    P = _tail(x)
    M = np.zeros((d + 4, d + 4))
    M[:d, :d] = K + lam * np.eye(d)
    M[:d, d:] = P
    M[d:, :d] = P.T
    rhs = np.zeros((d + 4, d))
    rhs[:d] = np.eye(d)
    G = np.linalg.solve(M, rhs)
    H = np.hstack([K, P]) @ G
    return G, H


def loo_error(H: np.ndarray, blocks) -> float:
    """Closed-form leave-one-out squared error of a linear smoother.

    Parameters
    ----------
    H : ndarray, shape (d, d)
        Hat matrix: the fitted values are ``H F``.
    blocks : iterable of ndarray, shape (d, r)
        Value matrices over the same d directions (e.g. ``U S`` of each view).

    Returns
    -------
    float
        ``sum ||(F - H F)_i / (1 - H_ii)||^2`` over rows and blocks (inf where
        some ``H_ii`` is 1: that smoother interpolates and cannot be judged).
    """
    gap = 1.0 - np.diag(H)
    if (gap < 1e-9).any():
        return float("inf")
    total = 0.0
    for F in blocks:
        R = (F - H @ F) / gap[:, None]
        total += float(np.einsum("ij,ij->", R, R))
    return total


class SmoothHemisphere:
    """The smooth (RBF + affine) interpolator of one light set, chosen by leave-one-out.

    Parameters
    ----------
    directions : array_like, shape (d, 3)
        The measured light directions (sample frame).
    blocks : sequence of ndarray, shape (d, r)
        The values that choose ``sigma`` and ``lambda`` (e.g. ``U S`` of each
        view that has these lights, one block per view and channel).
    sigma, lam : float, optional
        Fix the width and the ridge weight instead of choosing them.

    Attributes
    ----------
    directions : ndarray, shape (d, 3)
    sigma, lam : float
        The chosen (or given) width and ridge weight; None where the
        barycentric blend is used (a set smaller than :data:`MIN_LIGHTS`, or
        the leave-one-out winner).
    loo : float
        The chosen candidate's leave-one-out error (nan where given or too few lights).
    scores : dict[(float, float), float]
        The leave-one-out error of every candidate tried; the barycentric
        blend under the key ``("barycentric", None)``.
    """

    def __init__(self, directions, blocks=(), *, sigma: float | None = None, lam: float | None = None):
        self.directions = _unit(directions)
        if self.directions.ndim != 2 or len(self.directions) < 1:
            raise SamplingError(f"directions must have shape (d, 3) with d >= 1, got {self.directions.shape}")
        d = len(self.directions)
        self.scores: dict[tuple[float, float], float] = {}
        self.loo = float("nan")
        self.sigma: float | None = None
        self.lam: float | None = None
        self._G: np.ndarray | None = None
        self._bary: HemisphereInterpolator | None = None
        if (sigma is None) != (lam is None):
            raise SamplingError("give both sigma and lam, or neither (then both are chosen by leave-one-out)")
        if sigma is not None and not (np.isfinite(sigma) and sigma > 0 and np.isfinite(lam) and lam > 0):
            raise SamplingError(f"sigma and lam must be positive and finite, got {sigma!r}, {lam!r}")
        if d < MIN_LIGHTS:
            self._bary = HemisphereInterpolator(self.directions)
            return
        if sigma is not None:
            self.sigma, self.lam = float(sigma), float(lam)
            self._G = _cardinal(self.directions, self.sigma, self.lam)[0]
            return
        blocks = [np.asarray(b, dtype=np.float64) for b in blocks]
        if not blocks:
            raise SamplingError("choosing sigma and lam needs value blocks (d, r); or give both")
        for b in blocks:
            if b.ndim != 2 or b.shape[0] != d:
                raise SamplingError(f"value blocks must have shape ({d}, r), got {b.shape}")
        # The barycentric blend of today is a candidate too: where the lights are few (12 of a
        # photometric-stereo set) leave-one-out may find no smoother that predicts a left-out light better.
        bary = self._barycentric_loo(blocks)
        self.scores[("barycentric", None)] = bary
        best = None
        # Smoothest first (larger sigma, then larger lambda) and replaced only by a strictly smaller error,
        # so that ties (to rounding) go to the smoother candidate.
        for s in sorted(SIGMAS, reverse=True):
            for lm in sorted(LAMBDAS, reverse=True):
                try:
                    G, H = _cardinal(self.directions, s, lm)
                except np.linalg.LinAlgError:
                    continue
                err = loo_error(H, blocks)
                self.scores[(s, lm)] = err
                if best is None or err < best[0] * (1 - 1e-12):
                    best = (err, s, lm, G)
        if best is None or not np.isfinite(best[0]) or bary <= best[0]:
            self._bary = HemisphereInterpolator(self.directions)
            self.loo = bary
            return
        self.loo, self.sigma, self.lam, self._G = best

    def _barycentric_loo(self, blocks) -> float:
        """Leave-one-out error of the barycentric blend: each light predicted from a triangulation of the others."""
        d = len(self.directions)
        W = np.zeros((d, d))
        for i in range(d):
            others = np.delete(np.arange(d), i)
            index, w = HemisphereInterpolator(self.directions[others]).weights(self.directions[i : i + 1])
            np.add.at(W[i], others[index[0]], w[0])
        return float(sum(np.einsum("ij,ij->", F - W @ F, F - W @ F) for F in blocks))

    def __len__(self) -> int:
        return len(self.directions)

    @property
    def smooth(self) -> bool:
        """True where the RBF smoother is used (False: barycentric, too few lights)."""
        return self._G is not None

    def weights(self, v) -> np.ndarray:
        """Dense weights of query directions over the measured ones.

        Parameters
        ----------
        v : array_like, shape (q, 3)

        Returns
        -------
        ndarray, shape (q, d), float64
            ``f(v_q) = weights[q] @ F`` for values F (d, r). They sum to 1
            (the constant is in the tail) but may be negative.
        """
        q = _unit(v).reshape(-1, 3)
        d = len(self.directions)
        if self._G is None:
            index, w = self._bary.weights(q)
            out = np.zeros((len(q), d))
            np.add.at(out, (np.repeat(np.arange(len(q)), index.shape[1]), index.reshape(-1)), w.reshape(-1))
            return out
        out = np.empty((len(q), d))
        step = max(1, (1 << 21) // (d + 4))  # (step, d) kernel blocks of a few MB
        for lo in range(0, len(q), step):
            qs = q[lo : lo + step]
            out[lo : lo + step] = _kernel(qs, self.directions, self.sigma) @ self._G[:d] + _tail(qs) @ self._G[d:]
        return out

    def to_dict(self) -> dict:
        """What a client needs to recompute :meth:`weights` (JSON-ready)."""
        if self._G is None:
            return {"kind": "barycentric", **self._bary.to_dict()}
        return {
            "kind": "rbf",
            "directions": self.directions.tolist(),
            "sigma": self.sigma,
            "lambda": self.lam,
            "G": self._G.tolist(),
        }


class SmoothPairInterpolator:
    """Weights of (light, view) pairs: barycentric over views, smooth over each view's lights.

    Parameters
    ----------
    sampling : Sampling
    values : callable, optional
        ``values(rows) -> list of (len(rows), r) arrays``: the value blocks at
        the given sampling rows that choose each light set's smoother (for a
        model: ``U[rows] * S`` per channel; for a BTF: a sample of its
        columns). Without it, ``sigma`` and ``lam`` must be given.
    sigma, lam : float, optional
        Fix the smoother of every light set.
    max_views : int
        Views per light set used to choose its smoother (evenly spread): the
        leave-one-out error of a tensor sampling's 151 views is the same
        criterion as of a spread sample, at a tenth of the work.

    Attributes
    ----------
    pairs : PairInterpolator
        The barycentric structure (distinct views, their rows and light
        sets): the sampling's cached one (:func:`~.directions.pair_interpolator`).
    lights : list of SmoothHemisphere
        One per distinct light set (``pairs.lights``).
    """

    def __init__(self, sampling: Sampling, values=None, *, sigma=None, lam=None, max_views: int = 16):
        if not isinstance(sampling, Sampling):
            raise SamplingError(f"SmoothPairInterpolator needs a Sampling, got {type(sampling).__name__}")
        self.sampling = sampling
        self.pairs: PairInterpolator = pair_interpolator(sampling)
        self.lights: list[SmoothHemisphere] = []
        for s, hemi in enumerate(self.pairs.lights):
            views = np.flatnonzero(self.pairs.view_light_set == s)
            if len(views) > max_views:
                views = views[np.linspace(0, len(views) - 1, max_views).round().astype(int)]
            blocks = []
            if values is not None and sigma is None:
                for j in views:
                    blocks.extend(values(self.pairs.view_rows[j]))
            self.lights.append(SmoothHemisphere(hemi.directions, blocks, sigma=sigma, lam=lam))

    @property
    def width(self) -> int:
        """Slots per query: 3 views times the largest light set (1 view: its lights only)."""
        nl = max(len(h) for h in self.lights)
        return nl if len(self.pairs.view_rows) == 1 else 3 * nl

    def _groups(self, light, view):
        """The queries by (view slot, measured view): ``(a, j, sel, w)`` with ``w`` (len(sel), d_j) the
        light weights over view j's lights times the view weight: the one loop that :meth:`weights`
        and :meth:`apply` share.

        Returns
        -------
        q : int
            The number of queries.
        slots : int
            View slots per query (1 for a single-view sampling, else 3).
        groups : list of (int, int, ndarray, ndarray)
        """
        light, view = np.broadcast_arrays(np.asarray(light, dtype=np.float64), np.asarray(view, dtype=np.float64))
        light = light.reshape(-1, 3)
        view = view.reshape(-1, 3)
        if len(self.pairs.view_rows) == 1:
            vi = np.zeros((len(light), 1), dtype=np.int64)
            vw = np.ones((len(light), 1))
        else:
            vi, vw = self.pairs.views.weights(view)
        groups = []
        for a in range(vi.shape[1]):
            for j in np.unique(vi[:, a][vw[:, a] > 0]):
                sel = np.flatnonzero((vi[:, a] == j) & (vw[:, a] > 0))
                w = self.lights[self.pairs.view_light_set[j]].weights(light[sel])
                groups.append((a, int(j), sel, vw[sel, a, None] * w))
        return len(light), vi.shape[1], groups

    def weights(self, light, view) -> tuple[np.ndarray, np.ndarray]:
        """Rows and weights of query pairs (the form of :meth:`PairInterpolator.weights`).

        Parameters
        ----------
        light, view : array_like, shape (..., 3)

        Returns
        -------
        rows : ndarray, shape (..., a), int64
            Sampling rows (``a`` = :attr:`width`; unused slots repeat row 0
            with weight 0).
        weight : ndarray, shape (..., a), float64
            Summing to 1 per query; a smooth light set's weights may be
            negative.
        """
        shape = np.broadcast_shapes(np.shape(light)[:-1], np.shape(view)[:-1])
        q, slots, groups = self._groups(light, view)
        nl = max(len(h) for h in self.lights)
        rows = np.zeros((q, slots * nl), dtype=np.int64)
        weight = np.zeros((q, slots * nl))
        for a, j, sel, w in groups:
            r = self.pairs.view_rows[j]
            rows[sel, a * nl : a * nl + len(r)] = r
            weight[sel, a * nl : a * nl + len(r)] = w
        return rows.reshape(shape + (slots * nl,)), weight.reshape(shape + (slots * nl,))

    def apply(self, F, light, view):
        """Interpolated rows of matrices over the sampling: ``sum_a w_a F[row_a]``, by view groups.

        Parameters
        ----------
        F : ndarray, shape (n, r), or list of them
            One value row per sampling row (e.g. ``U[:, :r]`` of a channel);
            a list is interpolated with one computation of the weights (e.g.
            every channel of a model).
        light, view : array_like, shape (q, 3)

        Returns
        -------
        ndarray, shape (q, r), float64, or list of them (as F)
            Equal to ``einsum('qa,qar->qr', w, F[rows])`` with the weights of
            :meth:`weights`, computed as one (q_j, d) x (d, r) product per
            distinct view, without the (q, a, r) gather.
        """
        many = isinstance(F, (list, tuple))
        Fs = list(F) if many else [F]
        q, _, groups = self._groups(light, view)
        outs = [np.zeros((q, f.shape[1])) for f in Fs]
        for _, j, sel, w in groups:
            rows = self.pairs.view_rows[j]
            for f, out in zip(Fs, outs):
                out[sel] += w @ f[rows].astype(np.float64)
        return outs if many else outs[0]

    def to_dict(self) -> dict:
        """Everything a client needs to recompute :meth:`weights` (JSON-ready)."""
        d = self.pairs.to_dict()
        d["smooth_lights"] = [h.to_dict() for h in self.lights]
        return d
