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
A Gaussian radial basis function of the chord distance with a polynomial tail
``p(l)``, fitted with ridge regularisation (the RBF interpolant of Wahba's
smoothing splines, Wendland 2005, ch. 8):

.. math::

   f(l) = \\sum_i \\alpha_i \\exp\\left(-\\frac{|l - x_i|^2}{2 \\sigma^2}\\right)
          + \\beta^T p(l),
   \\qquad
   \\begin{pmatrix} K + \\lambda I & P \\\\ P^T & 0 \\end{pmatrix}
   \\begin{pmatrix} \\alpha \\\\ \\beta \\end{pmatrix} =
   \\begin{pmatrix} F \\\\ 0 \\end{pmatrix},

with ``K_ij`` the kernel between measured directions and ``P`` (d x t) the
tail at them, one of :data:`TAILS`: ``"affine"`` ``p(l) = [1, x, y, z]``
(t = 4) or ``"quadratic"`` ``p(l) = [1, x, y, z, x^2, xy, y^2]`` (t = 7, in
the light's components ``l = (x, y, z)``). Why these parts:

- the tail is reproduced exactly for every ``lambda`` (the side
  condition ``P^T alpha = 0``): a Lambertian surface without shadows,
  ``rho max(0, n . l)`` on the lit side, is affine in ``l``, so a Lambertian
  basis is recovered exactly (tested); the quadratic tail holds the six
  terms of a polynomial texture map (Malzbender et al. 2001, quadratic in
  ``(x, y)``), so a PTM is recovered exactly too;
- as ``lambda`` grows, ``alpha`` shrinks like ``1 / lambda`` and the fit
  tends to the least-squares fit of the tail alone: with the quadratic tail
  that is a PTM-like per-pixel quadratic (plus ``z``). The kernel matrix has
  a unit diagonal, so its norm is at most ``d`` (the number of lights); the
  grid's large end :data:`LAMBDAS` ``= 1e4`` is well beyond it for the light
  sets of photographs (11 to a few hundred lights), so that limit is a
  candidate itself, not only approached;
- away from the measured directions the Gaussian part decays and the
  tail remains: beyond the hull of the lights the function continues
  with the data's polynomial trend, bounded on the hemisphere (a polynomial
  of a unit vector), never ringing (tested against a stated factor);
- ``lambda > 0`` smooths: at a measured direction the value differs from
  the row by the ridge residual ``lambda alpha_i`` (zero as ``lambda -> 0``).

The tail, the width ``sigma`` and ``lambda`` -- or the barycentric blend of
:mod:`.directions` itself, each left-out light predicted from a triangulation
of the others -- are chosen from the data by leave-one-out cross-validation, in closed form for a linear smoother: with the hat matrix
``H`` (fitted values ``H F``), the leave-one-out residual of row ``i`` is
``(F - H F)_i / (1 - H_ii)`` (Wahba 1990, Thm. 4.2.1). The rows are measured
values: for a raw BTF a sample of its columns; for a model fitted to one-view
data (photographs) the same sample of the data it was fitted to, chosen after
the fit and recorded in the model (:func:`linbtf.render.record_smooth_choice`,
:func:`choice_record`, ``LinearModel.meta["smooth_choice"]``), because the model's own ``U S`` at a
training light comes from a basis fitted with that light in it, which makes a
smoother that follows single lights look better than it predicts left-out ones
(measured in docs/guide/interpolation.md); for other models (many views, out of
core, from other sources) and for bases their ``U S`` (the residual of ``U``
weighted by the singular values: the squared error of the model's prediction
of a left-out light, summed over channels and views). The grid
(:data:`TAILS` x :data:`SIGMAS` x :data:`LAMBDAS`) is fixed and stated, the
choice is recorded (:attr:`SmoothHemisphere.tail`, :attr:`SmoothHemisphere.sigma`,
:attr:`SmoothHemisphere.lam`).

A tail is a candidate only for a light set of at least its size plus two
directions (:func:`min_lights`: fit the tail, leave one out, keep one degree of
freedom); a set with fewer than :data:`MIN_LIGHTS` directions (too few for the
affine tail) keeps barycentric weights.

Views are interpolated as in :mod:`.directions` (barycentric over the
sampling's distinct views): the smooth part is the light, which is what
photographs (one view) and the dense light domes vary.

References
----------
.. [1] G. Wahba, "Spline Models for Observational Data", SIAM 1990.
.. [2] H. Wendland, "Scattered Data Approximation", Cambridge 2005.
.. [3] F. Ponchio, M. Corsini, R. Scopigno, "A compact representation of
   relightable images for the web", Web3D 2018 (PCA + RBF, the Relight format).
.. [4] T. Malzbender, D. Gelb, H. Wolters, "Polynomial texture maps",
   SIGGRAPH 2001.
"""

from __future__ import annotations

import numpy as np

from ..errors import SamplingError
from ..sampling import Sampling
from .directions import HemisphereInterpolator, PairInterpolator, pair_interpolator

__all__ = [
    "TAILS",
    "SIGMAS",
    "LAMBDAS",
    "MIN_LIGHTS",
    "SmoothHemisphere",
    "SmoothPairInterpolator",
    "loo_error",
    "min_lights",
    "choice_record",
    "record_matches",
    "tail_basis",
]

#: The polynomial tails, as the powers ``(a, b, c)`` of the terms ``x^a y^b z^c`` of a unit light
#: direction, in the order of the rows of :attr:`SmoothHemisphere.G` after the kernel rows. The
#: quadratic tail extends the affine one (same first four terms) by PTM's quadratic terms in (x, y).
#: The one definition of the tails: :func:`tail_basis` evaluates it, the Dr.Jit kernel reads the powers
#: (:class:`~linbtf.render.tables.KernelTables`), the viewer's copy (``directions.js``) is tested against it.
TAILS = {
    "affine": ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "quadratic": ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, 0, 0), (1, 1, 0), (0, 2, 0)),
}
#: Kernel widths tried (chord distance; 0.25 is about 14 degrees between directions).
SIGMAS = (0.12, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0)
#: Ridge weights tried (the kernel matrix has a unit diagonal, so these are relative to it). The large
#: end (1e2, 1e4) reaches the least-squares fit of the tail alone (the kernel's norm is at most the
#: number of lights): for the quadratic tail a PTM-like fit, which sparse light sets may prefer.
LAMBDAS = (1e-3, 1e-2, 1e-1, 1.0, 1e2, 1e4)


def min_lights(tail: str) -> int:
    """Fewest lights for a smooth fit with ``tail``: its terms, one left out and one degree of freedom."""
    return len(TAILS[tail]) + 2


#: Fewest lights of a view for any smooth fit (the affine tail's :func:`min_lights`).
MIN_LIGHTS = min_lights("affine")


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


def tail_basis(x, tail: str) -> np.ndarray:
    """The polynomial tail ``p(l)`` of :data:`TAILS` at unit directions.

    Parameters
    ----------
    x : ndarray, shape (q, 3)
        Unit directions.
    tail : {"affine", "quadratic"}

    Returns
    -------
    ndarray, shape (q, t)
        ``x^a y^b z^c`` for each term ``(a, b, c)`` of the tail (t = 4 or 7).
    """
    if tail not in TAILS:
        raise SamplingError(f"tail must be one of {tuple(TAILS)}, got {tail!r}")
    x = np.asarray(x, dtype=np.float64)
    powers = np.asarray(TAILS[tail], dtype=np.float64)  # (t, 3)
    return np.prod(x[:, None, :] ** powers[None], axis=2)


def _cardinal(x: np.ndarray, sigma: float, lam: float, tail: str = "affine") -> tuple[np.ndarray, np.ndarray]:
    """``G`` ((d + t) x d) with weights ``[k(l), p(l)] @ G``, and the hat matrix ``H`` (d x d)."""
    d = len(x)
    K = _kernel(x, x, sigma)
    P = tail_basis(x, tail)
    t = P.shape[1]
    M = np.zeros((d + t, d + t))
    M[:d, :d] = K + lam * np.eye(d)
    M[:d, d:] = P
    M[d:, :d] = P.T
    rhs = np.zeros((d + t, d))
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


def _compress(blocks: list[np.ndarray]) -> list[np.ndarray]:
    """One (d, d') block ``W`` with ``W W^T = sum_b F_b F_b^T`` where the blocks hold more than d columns.

    Every criterion here is a sum of ``||A F_b||^2`` over blocks for some (d, d) matrix ``A`` (the
    leave-one-out residual map of a candidate), which depends on the blocks only through that Gram
    matrix; ``W = R^T`` from the QR factorisation of the stacked ``F^T`` gives it without forming the
    Gram (so no squared condition number), and makes each candidate's cost independent of the number
    of value columns (a raw BTF's 4,096 per channel and view).
    """
    d = blocks[0].shape[0]
    if sum(b.shape[1] for b in blocks) <= d:
        return blocks
    R = np.asarray(np.linalg.qr(np.hstack(blocks).T, mode="r"))  # (min(d, cols), d)
    return [np.ascontiguousarray(R.T)]


class SmoothHemisphere:
    """The smooth (RBF + polynomial tail) interpolator of one light set, chosen by leave-one-out.

    Parameters
    ----------
    directions : array_like, shape (d, 3)
        The measured light directions (sample frame).
    blocks : sequence of ndarray, shape (d, r)
        The values that choose the tail, ``sigma`` and ``lambda`` (e.g. ``U S``
        of each view that has these lights, one block per view and channel).
    sigma, lam : float, optional
        Fix the width and the ridge weight instead of choosing them.
    tail : {"affine", "quadratic"}, optional
        With ``sigma`` and ``lam``: the tail (default ``"affine"``). Without
        them: the only tail tried (default: every tail of :data:`TAILS`).
    choice : dict, optional
        A choice made before (:attr:`choice` of another instance, e.g. on the
        data a model was fitted to, :func:`linbtf.render.record_smooth_choice`):
        that smoother, or the barycentric blend, without choosing again.

    Attributes
    ----------
    directions : ndarray, shape (d, 3)
    tail : str or None
        The chosen (or given) tail of :data:`TAILS`.
    sigma, lam : float or None
        The chosen (or given) width and ridge weight. All three are None where
        the barycentric blend is used (a set smaller than :func:`min_lights`
        of every tail allowed, or the leave-one-out winner).
    loo : float
        The chosen candidate's leave-one-out error (nan where given or too few lights).
    scores : dict[(str, float, float), float]
        The leave-one-out error of every candidate ``(tail, sigma, lam)`` tried;
        the barycentric blend under the key ``("barycentric", None, None)``.
    """

    def __init__(
        self,
        directions,
        blocks=(),
        *,
        sigma: float | None = None,
        lam: float | None = None,
        tail: str | None = None,
        choice: dict | None = None,
    ):
        self.directions = _unit(directions)
        if self.directions.ndim != 2 or len(self.directions) < 1:
            raise SamplingError(f"directions must have shape (d, 3) with d >= 1, got {self.directions.shape}")
        d = len(self.directions)
        self.scores: dict[tuple, float] = {}
        self.loo = float("nan")
        self.tail: str | None = None
        self.sigma: float | None = None
        self.lam: float | None = None
        self._G: np.ndarray | None = None
        self._bary: HemisphereInterpolator | None = None
        if choice is not None:
            if sigma is not None or lam is not None or tail is not None:
                raise SamplingError("give a choice, or sigma, lam and tail, not both")
            kind = choice.get("kind") if isinstance(choice, dict) else None
            if kind == "barycentric":
                self._bary = HemisphereInterpolator(self.directions)
                return
            if kind != "rbf":
                raise SamplingError(f"a smoother choice is {{'kind': 'rbf' | 'barycentric', ...}}, got {choice!r}")
            sigma, lam, tail = choice.get("sigma"), choice.get("lambda"), choice.get("tail")
            if tail not in TAILS or d < min_lights(tail):
                raise SamplingError(f"the choice {choice!r} does not fit a set of {d} lights (tails: {tuple(TAILS)})")
        if tail is not None and tail not in TAILS:
            raise SamplingError(f"tail must be one of {tuple(TAILS)}, got {tail!r}")
        if (sigma is None) != (lam is None):
            raise SamplingError("give both sigma and lam, or neither (then both are chosen by leave-one-out)")
        if sigma is not None and not (np.isfinite(sigma) and sigma > 0 and np.isfinite(lam) and lam > 0):
            raise SamplingError(f"sigma and lam must be positive and finite, got {sigma!r}, {lam!r}")
        if sigma is not None:
            tails = [tail or "affine"]
        else:
            tails = [tail] if tail is not None else list(TAILS)
        tails = [t for t in tails if d >= min_lights(t)]
        if not tails:
            self._bary = HemisphereInterpolator(self.directions)
            return
        if sigma is not None:
            self.tail, self.sigma, self.lam = tails[0], float(sigma), float(lam)
            self._G = _cardinal(self.directions, self.sigma, self.lam, self.tail)[0]
            return
        blocks = [np.asarray(b, dtype=np.float64) for b in blocks]
        if not blocks:
            raise SamplingError("choosing sigma and lam needs value blocks (d, r); or give both")
        for b in blocks:
            if b.ndim != 2 or b.shape[0] != d:
                raise SamplingError(f"value blocks must have shape ({d}, r), got {b.shape}")
        blocks = _compress(blocks)
        # The barycentric blend of today is a candidate too: where the lights are few (12 of a
        # photometric-stereo set) leave-one-out may find no smoother that predicts a left-out light better.
        bary = self._barycentric_loo(blocks)
        self.scores[("barycentric", None, None)] = bary
        best = None
        # Simplest first (the affine tail, then larger sigma, then larger lambda) and replaced only by a
        # strictly smaller error, so that ties (to rounding) go to the smoother candidate.
        for t in tails:
            for s in sorted(SIGMAS, reverse=True):
                for lm in sorted(LAMBDAS, reverse=True):
                    try:
                        G, H = _cardinal(self.directions, s, lm, t)
                    except np.linalg.LinAlgError:
                        continue
                    err = loo_error(H, blocks)
                    self.scores[(t, s, lm)] = err
                    if best is None or err < best[0] * (1 - 1e-12):
                        best = (err, t, s, lm, G)
        if best is None or not np.isfinite(best[0]) or bary <= best[0]:
            self._bary = HemisphereInterpolator(self.directions)
            self.loo = bary
            return
        self.loo, self.tail, self.sigma, self.lam, self._G = best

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
    def choice(self) -> dict:
        """What this smoother is, JSON-ready, to make it again (``choice=``) without choosing.

        ``{"kind": "rbf", "tail", "sigma", "lambda"}`` or ``{"kind": "barycentric"}``.
        """
        if self._G is None:
            return {"kind": "barycentric"}
        return {"kind": "rbf", "tail": self.tail, "sigma": self.sigma, "lambda": self.lam}

    @property
    def smooth(self) -> bool:
        """True where the RBF smoother is used (False: barycentric, too few lights)."""
        return self._G is not None

    @property
    def G(self) -> np.ndarray | None:
        """The smoother's coefficients, shape (d + t, d): weights ``[k(l), p(l)] @ G``; None where barycentric.

        The first d rows go with the Gaussians of the measured directions, the last t with the terms of
        :attr:`tail` (:func:`tail_basis`).
        """
        return self._G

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
        step = max(1, (1 << 21) // len(self._G))  # (step, d) kernel blocks of a few MB
        for lo in range(0, len(q), step):
            qs = q[lo : lo + step]
            out[lo : lo + step] = (
                _kernel(qs, self.directions, self.sigma) @ self._G[:d] + tail_basis(qs, self.tail) @ self._G[d:]
            )
        return out

    def to_dict(self) -> dict:
        """What a client needs to recompute :meth:`weights` (JSON-ready).

        ``{"kind": "rbf", "directions", "sigma", "lambda", "tail", "G"}`` or the barycentric
        blend's :meth:`~.directions.HemisphereInterpolator.to_dict` with ``"kind": "barycentric"``.
        A reader takes a missing ``"tail"`` as ``"affine"`` (what was written before the quadratic tail).
        """
        if self._G is None:
            return {"kind": "barycentric", **self._bary.to_dict()}
        return {
            "kind": "rbf",
            "directions": self.directions.tolist(),
            "sigma": self.sigma,
            "lambda": self.lam,
            "tail": self.tail,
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
        columns). Without it, ``sigma`` and ``lam`` (or ``record``) must be given.
    sigma, lam : float, optional
        Fix the smoother of every light set.
    tail : {"affine", "quadratic"}, optional
        As :class:`SmoothHemisphere`: the tail of a fixed smoother, or the only one tried.
    max_views : int
        Views per light set used to choose its smoother (evenly spread): the
        leave-one-out error of a tensor sampling's 151 views is the same
        criterion as of a spread sample, at a tenth of the work.
    record : dict, optional
        The smoothers chosen before (:func:`choice_record` of another
        interpolator over the same sampling, e.g. the one a fit chose on its
        data): made again, without choosing.

    Attributes
    ----------
    pairs : PairInterpolator
        The barycentric structure (distinct views, their rows and light
        sets): the sampling's cached one (:func:`~.directions.pair_interpolator`).
    lights : list of SmoothHemisphere
        One per distinct light set (``pairs.lights``).
    """

    def __init__(
        self, sampling: Sampling, values=None, *, sigma=None, lam=None, tail=None, max_views: int = 16, record=None
    ):
        if not isinstance(sampling, Sampling):
            raise SamplingError(f"SmoothPairInterpolator needs a Sampling, got {type(sampling).__name__}")
        self.sampling = sampling
        self.pairs: PairInterpolator = pair_interpolator(sampling)
        self.lights: list[SmoothHemisphere] = []
        if record is not None:
            if not record_matches(sampling, record):
                raise SamplingError(f"the smoother record does not fit the sampling {sampling.name!r}")
            for hemi, rec in zip(self.pairs.lights, record["light_sets"]):
                choice = {k: v for k, v in rec.items() if k != "lights"}
                self.lights.append(SmoothHemisphere(hemi.directions, choice=choice))
            return
        for s, hemi in enumerate(self.pairs.lights):
            views = np.flatnonzero(self.pairs.view_light_set == s)
            if len(views) > max_views:
                views = views[np.linspace(0, len(views) - 1, max_views).round().astype(int)]
            blocks = []
            if values is not None and sigma is None:
                for j in views:
                    blocks.extend(values(self.pairs.view_rows[j]))
            self.lights.append(SmoothHemisphere(hemi.directions, blocks, sigma=sigma, lam=lam, tail=tail))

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


def choice_record(interp: SmoothPairInterpolator) -> dict:
    """What each light set of ``interp`` chose, JSON-ready, to make the same smoothers again.

    Returns
    -------
    dict
        ``{"rows": n, "light_sets": [{"lights": d, **choice}, ...]}`` with each light set's
        :attr:`SmoothHemisphere.choice` and its number of lights, in the order of
        ``interp.pairs.lights``: :class:`SmoothPairInterpolator` takes it as ``record=``.
    """
    return {
        "rows": int(interp.sampling.n),
        "light_sets": [{"lights": len(h), **h.choice} for h in interp.lights],
    }


def record_matches(sampling: Sampling, record) -> bool:
    """True where ``record`` (:func:`choice_record`) was made on a sampling of this structure.

    The same number of rows and the same light sets, by count and size: what a
    model's sampling keeps from its fit. A record of another sampling (a
    subset's, a reconstruction's after a change of rows) does not match.
    """
    try:
        sets = record["light_sets"]
        if int(record["rows"]) != sampling.n:
            return False
        lights = pair_interpolator(sampling).lights
        return len(sets) == len(lights) and all(int(r["lights"]) == len(h) for r, h in zip(sets, lights))
    except (KeyError, TypeError, ValueError):
        return False
