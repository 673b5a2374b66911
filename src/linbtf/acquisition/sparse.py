"""Sparse acquisition: measure a few images, reconstruct the whole BTF from a basis.

den Brok et al. 2015, section 4.1, equation (1); DESIGN.md section 2.5. With
an orthonormal ABRDF basis U (n x k) and a binary selection M of s rows (the
measured angle pairs), a BTF B (n x m) is filled in from its measured rows
``B~ = M B`` (s x m) as::

    B ~ U (M U)^+ B~                                    (plain, eq. 1)
    B ~ U V diag(sigma / (sigma^2 + lambda)) W^T B~     (Tikhonov, M U = W Sigma V^T)
    B ~ U T A'^T (A' A'^T + alpha I)^-1 B~              (MAP, A' = M U T, T = diag(tau))

The MAP estimate is the posterior mean under a Gaussian prior on the
coefficients, ``x ~ N(0, c diag(tau^2))`` with tau the basis' singular values
(the spread of the training data along each basis vector), and white
measurement noise of variance ``c alpha``; c and alpha are set by maximising
the marginal likelihood of the measured data (type-II maximum likelihood)
unless given.

Choosing M (:func:`select`): the greedy algorithm of Matusik et al. 2003 adds,
one at a time, the angle pair that keeps the condition number kappa(M U)
lowest; the variant of Nielsen, Jensen and Ramamoorthi 2015 scores only a
random set of candidates per step and then refines the selection by local
swaps. A real device measures whole images (every row here is one), and a
dome shoots every light for one camera position: ``groups="view"`` selects
whole camera positions, ``groups="light"`` whole lights.

Apparent BTFs (den Brok, Steinhausen, Hullin, Klein, WSCG 2014): affine
models fitted to clusters of 3 x 3 texel patches (the 9 ABRDFs stacked), the
cluster of each patch chosen from its sparse measurements (smallest residual),
overlapping patches averaged (:func:`train_patches`, :func:`reconstruct_patches`).
The patches are coded over a per-texel ABRDF basis (9 coefficient vectors of
length k instead of 9 ABRDFs of length n), which keeps the models small; the
reconstruction is then exact up to that basis' projection error.

A naive baseline, what a user without a basis might do: every missing image
copied from the nearest measured angle pair (:func:`nearest_fill`).

References
----------
.. [1] W. Matusik, H. Pfister, M. Brand, L. McMillan, "Efficient isotropic
   BRDF measurement", EGSR 2003.
.. [2] J. B. Nielsen, H. W. Jensen, R. Ramamoorthi, "On optimal, minimal BRDF
   sampling for reflectance acquisition", ACM TOG 34(6), 2015.
.. [3] D. den Brok, H. C. Steinhausen, M. B. Hullin, R. Klein, "Patch-based
   sparse reconstruction of material BTFs", Journal of WSCG 22(2), 2014.
.. [4] G. H. Golub, M. Heath, G. Wahba, "Generalized cross-validation as a
   method for choosing a good ridge parameter", Technometrics 21, 1979.
.. [5] P. C. Hansen, "Analysis of discrete ill-posed problems by means of the
   L-curve", SIAM Review 34, 1992.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_write
from ..basis import Basis
from ..btf import Btf
from ..errors import AcquisitionError, SamplingError, ShapeError
from ..linalg._blocks import column_blocks
from ..sampling import Sampling, _as_rows

__all__ = [
    "select", "reconstruct", "reconstruct_btf", "condition_number", "noise_gain", "row_groups",
    "Plan", "plan", "nearest_fill", "PatchModel", "train_patches", "reconstruct_patches",
    "SELECT_METHODS", "RECONSTRUCT_METHODS",
]

SELECT_METHODS = ("greedy", "nielsen")
RECONSTRUCT_METHODS = ("pinv", "tikhonov", "map")

_EPS32 = float(np.finfo(np.float32).eps)
_PLAN_FORMAT = "linbtf-sparse-plan"
_PLAN_VERSION = 1


# -- inputs ---------------------------------------------------------------------------------------

def _basis_parts(U) -> tuple[np.ndarray, np.ndarray | None, Sampling | None]:
    """(U as float64 (n, k), singular values or None, sampling or None) of a Basis or a matrix."""
    if isinstance(U, Basis):
        return np.asarray(U.U, dtype=np.float64), np.asarray(U.S, dtype=np.float64), U.sampling
    U = np.asarray(U)
    if U.ndim != 2 or U.shape[0] < 1 or U.shape[1] < 1:
        raise ShapeError(f"the basis must be an (n, k) matrix, got shape {U.shape}")
    if not np.issubdtype(U.dtype, np.number):
        raise ShapeError(f"the basis must be numeric, got dtype {U.dtype}")
    U = np.asarray(U, dtype=np.float64)
    if not np.isfinite(U).all():
        raise ShapeError("the basis holds NaN or Inf")
    return U, None, None


def _check_sampling(basis_sampling: Sampling | None, sampling: Sampling | None, what: str) -> None:
    if basis_sampling is None or sampling is None:
        return
    if basis_sampling != sampling:
        raise SamplingError(
            f"the basis was trained on the sampling {basis_sampling.name!r} ({basis_sampling.n} pairs), "
            f"but {what} uses {sampling.name!r} ({sampling.n} pairs): a basis only fits its own sampling")


def _check_budget(budget, n: int) -> int:
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)):
        raise AcquisitionError(f"the budget must be an integer number of images, got {budget!r}")
    if not 1 <= budget <= n:
        raise AcquisitionError(f"a budget of {budget} images is impossible: it must lie in [1, {n}] "
                               f"(the sampling has {n} angle pairs)")
    return int(budget)


def _check_rows(rows, n: int) -> np.ndarray:
    rows = _as_rows(rows, n)
    uniq, counts = np.unique(rows, return_counts=True)
    if (counts > 1).any():
        raise AcquisitionError(f"angle pair(s) {uniq[counts > 1][:5].tolist()} selected more than once")
    return rows


def _check_measured(measured, rows: np.ndarray) -> np.ndarray:
    measured = np.asarray(measured)
    if measured.ndim != 2 or measured.shape[0] != rows.size:
        raise ShapeError(f"measured values must have shape ({rows.size}, m) for {rows.size} selected rows, "
                         f"got {measured.shape}")
    if not np.issubdtype(measured.dtype, np.number):
        raise ShapeError(f"measured values must be numeric, got dtype {measured.dtype}")
    for cols in column_blocks(*measured.shape):
        bad = ~np.isfinite(measured[:, cols])
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise AcquisitionError(f"measured values hold NaN or Inf: first at measured row {i} "
                                   f"(angle pair {rows[i]}), column {cols.start + j}")
    return measured


# -- condition numbers ------------------------------------------------------------------------------

def condition_number(A: np.ndarray) -> float:
    """kappa(A) = sigma_max / sigma_min over the min(s, k) singular values of an (s, k) matrix.

    For s < k (fewer measurements than basis vectors) this is the condition of
    the s rows; ``inf`` when A does not have full rank min(s, k).
    """
    sv = np.linalg.svd(np.asarray(A, dtype=np.float64), compute_uv=False)
    return _kappa_of(sv, *A.shape)


def _kappa_of(sv: np.ndarray, s: int, k: int) -> float:
    if sv.size == 0 or sv[0] == 0:
        return float("inf")
    if sv[-1] <= sv[0] * max(s, k) * np.finfo(np.float64).eps:
        return float("inf")
    return float(sv[0] / sv[-1])


def noise_gain(A: np.ndarray) -> float:
    """Expected noise gain of the plain solve, relative to measuring everything.

    With white measurement noise of standard deviation sigma, the coefficients
    ``(M U)^+ e`` carry noise of total variance ``sigma^2 sum_i 1 / sigma_i^2``
    (sigma_i the singular values of A = M U); a full measurement projected
    onto the orthonormal basis carries ``sigma^2 k``. The gain is the ratio of
    their standard deviations, ``sqrt(sum_i sigma_i^-2 / k)``: 1 means as good
    as a full measurement, 10 means ten times the noise. ``inf`` when A is
    singular.

    Parameters
    ----------
    A : ndarray, shape (s, k)
    """
    A = np.asarray(A, dtype=np.float64)
    sv = np.linalg.svd(A, compute_uv=False)
    if not np.isfinite(_kappa_of(sv, *A.shape)):
        return float("inf")
    return float(np.sqrt(np.sum(1.0 / sv**2) / A.shape[1]))


def _secular_root(D: np.ndarray, W: np.ndarray, lo: np.ndarray, hi: np.ndarray, rtol: float = 1e-10):
    """Root of ``f(mu) = 1 + sum_i W_i / (D_i - mu)`` in the bracket (lo, hi), per row (bisection).

    D : (p,), W : (c, p), lo/hi : (c,). f is increasing between its poles, so
    bisection keeps the bracket; ``ceil(log2(1 / rtol))`` halvings leave
    ``rtol`` of the bracket's width (kappa to ~1e-10 relative: enough to rank
    candidates). Bisection rather than Newton: near a pole Newton falls back
    to halving anyway, and measured slower.
    """
    lo, hi = lo.astype(np.float64), hi.astype(np.float64)
    buf = np.empty_like(W, dtype=np.float64)
    for _ in range(int(np.ceil(-np.log2(rtol)))):
        mid = 0.5 * (lo + hi)
        np.subtract(D[None, :], mid[:, None], out=buf)
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(W, buf, out=buf)
        f = 1.0 + buf.sum(axis=1)
        neg = ~(f >= 0)  # NaN (mid on a pole) counts as left of the root
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return 0.5 * (lo + hi)


def _kappa_adding_rows(d: np.ndarray, V: np.ndarray, k: int, cand: np.ndarray) -> np.ndarray:
    """kappa of ``[A; u]`` for every candidate row u, from the eigenpairs of ``A^T A``.

    Adding a row is a rank-one update ``A^T A + u u^T``: its extreme
    eigenvalues are roots of the secular equation ``1 + sum_i w_i / (d_i - mu)``
    with ``w = (V^T u)^2`` (Golub 1973), bracketed by interlacing:
    ``d_1 <= mu_1 <= d_2`` and ``d_r <= mu_max <= d_r + |u|^2``. When A has
    rank r < k, the part of u outside A's row space adds a pole at 0 of weight
    ``|u|^2 - |V^T u|^2`` (a new direction); without it the rank does not grow
    and kappa is infinite.

    Parameters
    ----------
    d : ndarray, shape (r,)
        Nonzero eigenvalues of A^T A, ascending.
    V : ndarray, shape (k, r)
        Their eigenvectors.
    cand : ndarray, shape (c, k)
        Candidate rows.

    Returns
    -------
    ndarray, shape (c,)
    """
    Z = cand @ V
    w = Z * Z
    norm2 = np.einsum("ij,ij->i", cand, cand)
    if d.size < k:
        rho2 = np.maximum(norm2 - w.sum(axis=1), 0.0)
        D = np.concatenate([[0.0], d])
        W = np.hstack([rho2[:, None], w])
    else:
        D, W = d, w
    c = cand.shape[0]
    top = _secular_root(D, W, np.full(c, D[-1]), D[-1] + W.sum(axis=1))
    if D.size == 1:
        low = top
    else:
        low = _secular_root(D, W, np.full(c, D[0]), np.full(c, D[1]))
    # rank of the result: the smallest new eigenvalue must stand clear of round-off
    tol = top * max(d.size + 1, k) * np.finfo(np.float64).eps * 16
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.sqrt(top / low)
    return np.where(low > tol, kappa, np.inf)


def _eig_rows(U: np.ndarray, rows: list[int], G: np.ndarray):
    """Nonzero eigenpairs (ascending) of ``A^T A`` for A = U[rows]; G = A^T A accumulated."""
    s, k = len(rows), U.shape[1]
    if s < k:
        # the s x k side is cheaper: A = P diag(sv) Q^T, A^T A = Q diag(sv^2) Q^T
        _, sv, Qt = np.linalg.svd(U[rows], full_matrices=False)
        d, V = sv[::-1] ** 2, Qt[::-1].T
    else:
        d, V = np.linalg.eigh(G)
    keep = d > d.max() * max(s, k) * np.finfo(np.float64).eps * 16
    return d[keep], V[:, keep]


def _kappa_adding_units(U: np.ndarray, rows: list[int], units: Sequence[np.ndarray]) -> np.ndarray:
    """kappa of ``U[rows + unit]`` for each candidate unit (a group of rows), by SVD."""
    out = np.empty(len(units))
    for i, unit in enumerate(units):
        A = U[np.concatenate([np.asarray(rows, dtype=np.int64), unit])]
        out[i] = condition_number(A)
    return out


# -- selection --------------------------------------------------------------------------------------

def row_groups(sampling: Sampling, by: str) -> np.ndarray:
    """Label of every row's camera position (``by="view"``) or light (``by="light"``).

    On a tensor-product sampling the labels come from the grid (row =
    light + nL * view); otherwise rows with the same direction share a label.

    Returns
    -------
    ndarray of int, shape (n,)
    """
    if by not in ("view", "light"):
        raise AcquisitionError(f"groups must be 'view', 'light', or an array of labels; got {by!r}")
    if sampling.grid is not None:
        nl, _ = sampling.grid
        idx = np.arange(sampling.n)
        return idx // nl if by == "view" else idx % nl
    dirs = sampling.view if by == "view" else sampling.light
    _, labels = np.unique(np.round(dirs, 9), axis=0, return_inverse=True)
    return labels.reshape(-1)


def _units(groups, n: int, sampling: Sampling | None) -> list[np.ndarray] | None:
    if groups is None:
        return None
    if isinstance(groups, str):
        if sampling is None:
            raise AcquisitionError(f"groups={groups!r} needs the sampling: pass a Basis or sampling=")
        labels = row_groups(sampling, groups)
    else:
        labels = np.asarray(groups)
        if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer):
            raise AcquisitionError(f"group labels must be an integer array of shape ({n},), got "
                                   f"{labels.shape} {labels.dtype}")
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    return [np.sort(u) for u in np.split(order, bounds)]


def select(U, budget: int, method: str = "greedy", rng=None, *, groups=None, candidates: int | None = None,
           sweeps: int = 2, sampling: Sampling | None = None, progress: bool = False) -> np.ndarray:
    """Choose the angle pairs to measure: rows of U keeping kappa(M U) low.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
        The basis the data will be reconstructed with.
    budget : int
        Images (rows) to measure, in [1, n]. With ``groups`` the selection is
        made of whole groups and holds at most ``budget`` rows.
    method : {"greedy", "nielsen"}
        ``greedy``: Matusik et al. 2003, every step adds the row (or group)
        whose addition gives the smallest kappa, scoring every remaining
        candidate (or ``candidates`` random ones). ``nielsen``: Nielsen, Jensen
        and Ramamoorthi 2015, each step scores ``candidates`` random candidates
        (default ``max(64, 2 k)``), then ``sweeps`` rounds of local swaps
        replace a selected row (group) by a random candidate whenever that
        lowers kappa.
    rng : numpy.random.Generator, int or None
        Source of the random candidates.
    groups : {"view", "light"} or ndarray of int, shape (n,), optional
        Select whole camera positions or whole lights (or any labelled groups).
    candidates : int, optional
        Candidates scored per step (default: all for ``greedy``).
    sweeps : int
        Swap rounds of ``nielsen``.
    sampling : Sampling, optional
        The sampling, for ``groups`` given by name when U is a matrix; must
        equal the basis' own when U is a Basis.
    progress : bool

    Returns
    -------
    ndarray of int64, shape (s,)
        Row indices in the order chosen (a greedy selection's prefixes are
        its selections for smaller budgets).

    Raises
    ------
    AcquisitionError
        A budget outside [1, n], smaller than every group, or unknown method.
    SamplingError
        ``sampling`` differs from the basis' own.
    """
    if method not in SELECT_METHODS:
        raise AcquisitionError(f"unknown selection method {method!r}; choose one of {SELECT_METHODS}")
    U, _, bsamp = _basis_parts(U)
    _check_sampling(bsamp, sampling, "the selection")
    n, k = U.shape
    budget = _check_budget(budget, n)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    units = _units(groups, n, sampling or bsamp)
    if units is None:
        units = [np.array([i]) for i in range(n)]
        singletons = True
    else:
        singletons = all(u.size == 1 for u in units)
        if min(u.size for u in units) > budget:
            raise AcquisitionError(f"a budget of {budget} images holds no whole group (the smallest has "
                                   f"{min(u.size for u in units)} rows)")
    if candidates is None and method == "nielsen":
        candidates = max(64, 2 * k)
    if candidates is not None and candidates < 1:
        raise AcquisitionError(f"candidates must be positive, got {candidates}")
    from threadpoolctl import threadpool_limits

    # Thousands of small factorisations: threads only contend (35x slower on a loaded 2-core machine).
    with threadpool_limits(limits=1, user_api="blas"):
        return _select(U, budget, method, gen, units, singletons, candidates, sweeps, progress)


def _select(U, budget, method, gen, units, singletons, candidates, sweeps, progress) -> np.ndarray:
    from tqdm.auto import tqdm

    k = U.shape[1]

    def score(rows, G, cand_units):
        if not rows:
            # one row (group) alone: kappa of its own rows (1 for any nonzero row); ties go to the most energy
            if singletons:
                norm2 = np.einsum("ij,ij->i", U[np.concatenate(cand_units)], U[np.concatenate(cand_units)])
                return np.where(norm2 > 0, 1.0 - 1e-12 * norm2, np.inf)
            return np.array([condition_number(U[u]) - 1e-12 * np.sum(U[u] ** 2) for u in cand_units])
        if singletons:
            d, V = _eig_rows(U, rows, G)
            return _kappa_adding_rows(d, V, k, U[np.concatenate(cand_units)])
        return _kappa_adding_units(U, rows, cand_units)

    chosen: list[int] = []  # unit indices
    rows: list[int] = []
    G = np.zeros((k, k))
    free = np.ones(len(units), dtype=bool)
    sizes = np.array([u.size for u in units])
    bar = tqdm(total=budget, desc=f"select ({method})", unit="image", disable=not progress)
    while True:
        room = budget - len(rows)
        pool = np.flatnonzero(free & (sizes <= room))
        if pool.size == 0:
            break
        if candidates is not None and pool.size > candidates:
            pool = gen.choice(pool, candidates, replace=False)
        kap = score(rows, G, [units[i] for i in pool])
        best = int(pool[int(np.argmin(kap))])
        chosen.append(best)
        free[best] = False
        rows.extend(units[best].tolist())
        G += U[units[best]].T @ U[units[best]]
        bar.update(units[best].size)
    bar.close()

    if method == "nielsen" and len(chosen) > 1:
        current = condition_number(U[rows])
        for _ in range(int(sweeps)):
            improved = False
            for pos in range(len(chosen)):
                out_unit = units[chosen[pos]]
                leaving = set(out_unit.tolist())
                rest = [r for r in rows if r not in leaving]
                room = budget - len(rest)
                pool = np.flatnonzero(free & (sizes <= room))
                if pool.size == 0:
                    continue
                if pool.size > candidates:
                    pool = gen.choice(pool, candidates, replace=False)
                Gr = G - U[out_unit].T @ U[out_unit]
                kap = score(rest, Gr, [units[i] for i in pool])
                j = int(np.argmin(kap))
                if kap[j] < current * (1 - 1e-9):
                    new = int(pool[j])
                    free[chosen[pos]], free[new] = True, False
                    chosen[pos] = new
                    rows = rest + units[new].tolist()
                    G = Gr + U[units[new]].T @ U[units[new]]
                    current = float(kap[j])
                    improved = True
            if not improved:
                break
        rows = [r for i in chosen for r in units[i].tolist()]
    return np.asarray(rows, dtype=np.int64)


# -- plans ---------------------------------------------------------------------------------------------

@dataclass
class Plan:
    """An acquisition plan: which angle pairs to measure, and what to expect.

    Attributes
    ----------
    rows : ndarray of int64, shape (s,)
        Angle pairs to measure, in the order chosen.
    sampling : Sampling
        The full sampling (n pairs) the rows index.
    k : int
        Basis vectors the plan was made for.
    kappa : float
        kappa(M U).
    noise_gain : float
        See :func:`noise_gain`.
    method : str
    groups : str or None
    basis : dict
        Provenance of the basis (name, channel, colour model, materials).
    """

    rows: np.ndarray
    sampling: Sampling
    k: int
    kappa: float
    noise_gain: float
    method: str
    groups: str | None = None
    basis: dict[str, Any] = field(default_factory=dict)

    @property
    def budget(self) -> int:
        return int(self.rows.size)

    @property
    def fraction(self) -> float:
        return self.rows.size / self.sampling.n

    def to_dict(self) -> dict:
        s = self.sampling
        return {
            "format": _PLAN_FORMAT, "version": _PLAN_VERSION, "method": self.method, "groups": self.groups,
            "budget": self.budget, "n": s.n, "fraction": self.fraction, "k": self.k,
            "kappa": self.kappa if np.isfinite(self.kappa) else None,
            "noise_gain": self.noise_gain if np.isfinite(self.noise_gain) else None,
            "basis": self.basis, "rows": self.rows.tolist(),
            "pairs": [{"row": int(r), "light": s.light[r].tolist(), "view": s.view[r].tolist(),
                       "light_theta_deg": float(np.rad2deg(s.light_theta[r])),
                       "light_phi_deg": float(np.rad2deg(s.light_phi[r])),
                       "view_theta_deg": float(np.rad2deg(s.view_theta[r])),
                       "view_phi_deg": float(np.rad2deg(s.view_phi[r]))} for r in self.rows],
            "sampling": s.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Plan":
        if not isinstance(d, dict) or d.get("format") != _PLAN_FORMAT:
            raise AcquisitionError(f"not a linbtf acquisition plan (format != {_PLAN_FORMAT!r})")
        if d.get("version") != _PLAN_VERSION:
            raise AcquisitionError(f"unsupported plan version {d.get('version')!r}")
        try:
            sampling = Sampling.from_dict(d["sampling"])
            rows = _check_rows(np.asarray(d["rows"], dtype=np.int64), sampling.n)
            nan = float("nan")
            return cls(rows, sampling, int(d["k"]), float(d["kappa"]) if d["kappa"] is not None else nan,
                       float(d["noise_gain"]) if d["noise_gain"] is not None else nan, str(d["method"]),
                       d.get("groups"), dict(d.get("basis") or {}))
        except KeyError as exc:
            raise AcquisitionError(f"the plan lacks the field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            if isinstance(exc, (AcquisitionError, SamplingError)):
                raise
            raise AcquisitionError(f"the plan holds an invalid value ({exc})") from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the plan as JSON (atomically)."""
        path = Path(path)
        with atomic_write(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Plan":
        try:
            with open(path, encoding="utf-8") as fh:
                d = json.load(fh)
        except json.JSONDecodeError as exc:
            raise AcquisitionError(f"{path}: not valid JSON ({exc})") from None
        try:
            return cls.from_dict(d)
        except (AcquisitionError, SamplingError) as exc:
            raise type(exc)(f"{path}: {exc}") from None


def plan(basis: Basis, budget: int, method: str = "greedy", rng=None, **options) -> Plan:
    """:func:`select` on a basis, with kappa(M U) and the noise gain reported.

    Parameters
    ----------
    basis : Basis
    budget, method, rng, **options
        As for :func:`select` (``groups``, ``candidates``, ``sweeps``, ``progress``).
    """
    if not isinstance(basis, Basis):
        raise AcquisitionError(f"plan needs a linbtf Basis (it records its sampling), got {type(basis).__name__}")
    rows = select(basis, budget, method, rng, **options)
    A = np.asarray(basis.U[rows], dtype=np.float64)
    groups = options.get("groups")
    return Plan(rows, basis.sampling, basis.k, condition_number(A), noise_gain(A), method,
                groups if isinstance(groups, str) or groups is None else "custom",
                {"name": basis.meta.get("name"), "channel": basis.channel, "color_model": basis.color_model,
                 "materials": list(basis.materials), "k": basis.k})


# -- reconstruction -------------------------------------------------------------------------------------

def _gcv_lambda(sv: np.ndarray, energy: np.ndarray, perp: float, s: int, grid: np.ndarray) -> float:
    """GCV (Golub, Heath, Wahba 1979) over a grid of lambdas, all columns sharing lambda.

    ``GCV(l) = ||(I - H_l) B~||^2 / tr(I - H_l)^2`` with ``H_l = A (A^T A + l)^-1 A^T``;
    in the SVD, the residual is ``sum_i (l / (s_i^2 + l))^2 E_i + E_perp``.
    """
    g = sv[None, :] ** 2
    filt = grid[:, None] / (g + grid[:, None])  # 1 - filter factor
    res = (filt**2 * energy[None, :]).sum(axis=1) + perp
    trace = (s - sv.size) + filt.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        gcv = res / trace**2
    gcv[~np.isfinite(gcv)] = np.inf
    return float(grid[int(np.argmin(gcv))])


def _lcurve_lambda(sv: np.ndarray, energy: np.ndarray, perp: float, grid: np.ndarray) -> float:
    """The corner of the L-curve (Hansen 1992): the point of largest curvature of
    (log residual norm, log solution norm) over the lambda grid."""
    g = sv[None, :] ** 2
    lam = grid[:, None]
    res = ((lam / (g + lam)) ** 2 * energy[None, :]).sum(axis=1) + perp
    sol = ((sv[None, :] / (g + lam)) ** 2 * energy[None, :]).sum(axis=1)
    x, y, t = 0.5 * np.log(res), 0.5 * np.log(sol), np.log(grid)
    dx, dy = np.gradient(x, t), np.gradient(y, t)
    ddx, ddy = np.gradient(dx, t), np.gradient(dy, t)
    with np.errstate(divide="ignore", invalid="ignore"):
        curv = (dx * ddy - ddx * dy) / (dx**2 + dy**2) ** 1.5
    curv[~np.isfinite(curv)] = -np.inf
    inner = slice(2, -2)  # finite differences are one-sided at the ends
    return float(grid[inner][int(np.argmax(curv[inner]))])


def _evidence_alpha(sv: np.ndarray, energy: np.ndarray, perp: float, s: int, m: int,
                    grid: np.ndarray) -> tuple[float, float]:
    """Type-II maximum likelihood of (c, alpha) for ``b ~ N(0, c (A' A'^T + alpha I))``, m columns.

    The covariance has eigenvalues ``c (s_i^2 + alpha)`` along the left
    singular vectors of A' and ``c alpha`` on the rest; c is profiled out in
    closed form, alpha searched on the grid.
    """
    g = sv[None, :] ** 2
    a = grid[:, None]
    c = ((energy[None, :] / (g + a)).sum(axis=1) + perp / grid) / (m * s)
    nll = np.log(g + a).sum(axis=1) + (s - sv.size) * np.log(grid) + s * np.log(c)
    i = int(np.argmin(nll))
    return float(grid[i]), float(c[i])


def _solve_operator(A: np.ndarray, measured: np.ndarray, method: str, *, tau: np.ndarray | None, lam,
                    noise_var, prior_var, rcond: float | None) -> tuple[np.ndarray, dict]:
    """The k x s matrix P with coefficients X = P B~, and what was chosen on the way."""
    s, k = A.shape
    info: dict[str, Any] = {"method": method, "s": s, "k": k}
    if method == "map":
        if (noise_var is None) != (prior_var is None):
            raise AcquisitionError("give the MAP's noise_var and prior_var together (the closed-form posterior "
                                   "mean), or neither (both set by maximum marginal likelihood)")
        if prior_var is not None:
            prior_var = np.asarray(prior_var, dtype=np.float64)
            if prior_var.shape != (k,) or not (prior_var > 0).all():
                raise AcquisitionError(f"prior variances must be {k} positive values, got shape {prior_var.shape}")
            tau = np.sqrt(prior_var)
        elif tau is None:
            raise AcquisitionError("the MAP estimate needs the basis' singular values: pass a Basis, S= or prior_var=")
        Aw = A * tau[None, :]
    else:
        Aw = A
    W, sv, Vt = np.linalg.svd(Aw, full_matrices=False)
    info["kappa"] = _kappa_of(sv, s, k)
    if method == "pinv":
        tol = sv[0] * max(s, k) * _EPS32 if rcond is None else sv[0] * rcond
        if sv[-1] <= tol:
            raise AcquisitionError(
                f"M U ({s} x {k}) is singular to float32 precision (sigma_min / sigma_max = "
                f"{sv[-1] / sv[0]:.3g} <= {tol / sv[0]:.3g}): the selected rows do not determine the "
                "coefficients; measure other angle pairs, use fewer basis vectors, or a regularised method")
        return (Vt.T / sv) @ W.T, info
    # regularised: per-mode energies of the data for the parameter choice (one pass over the columns)
    # the data's energy per mode is needed only where a rule picks the parameter
    if (method == "tikhonov" and isinstance(lam, str)) or (method == "map" and prior_var is None):
        energy = np.zeros(sv.size)
        total = 0.0
        W32 = W.astype(np.float64)
        for cols in column_blocks(*measured.shape):
            b = np.asarray(measured[:, cols], dtype=np.float64)
            c = W32.T @ b
            energy += np.einsum("ij,ij->i", c, c)
            total += float(np.einsum("ij,ij->", b, b))
        perp = max(total - float(energy.sum()), 0.0)
        grid = sv[0] ** 2 * np.logspace(-12, 2, 169)
    if method == "tikhonov":
        if isinstance(lam, str):
            if lam == "gcv":
                lam_v = _gcv_lambda(sv, energy, perp, s, grid)
            elif lam == "lcurve":
                lam_v = _lcurve_lambda(sv, energy, perp, grid)
            else:
                raise AcquisitionError(f"lam must be a number, 'gcv' or 'lcurve'; got {lam!r}")
        else:
            lam_v = float(lam)
            if not np.isfinite(lam_v) or lam_v < 0:
                raise AcquisitionError(f"lambda must be finite and >= 0, got {lam}")
        info["lambda"] = lam_v
        info["lambda_rule"] = lam if isinstance(lam, str) else "given"
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(sv**2 + lam_v > 0, sv / (sv**2 + lam_v), 0.0)
        return (Vt.T * f) @ W.T, info
    # MAP: posterior mean in whitened coordinates, y = A'^T (A' A'^T + alpha)^-1 b, x = tau * y
    if prior_var is not None:
        alpha = float(noise_var)
        if not np.isfinite(alpha) or alpha <= 0:
            raise AcquisitionError(f"noise variance must be positive, got {noise_var}")
        info.update(alpha=alpha, noise_var=alpha, prior_rule="given")
    else:
        alpha, c = _evidence_alpha(sv, energy, perp, s, measured.shape[1], grid)
        info.update(alpha=alpha, prior_scale=c, noise_var=c * alpha, prior_rule="evidence")
    f = sv / (sv**2 + alpha)
    return (tau[:, None] * (Vt.T * f)) @ W.T, info


def reconstruct(U, rows, measured, method: str = "pinv", *, lam="gcv", S=None, noise_var=None,
                prior_var=None, rcond: float | None = None, out: np.ndarray | None = None,
                sampling: Sampling | None = None, return_info: bool = False):
    """The full (n x m) matrix from its measured rows, through a basis.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
        Orthonormal basis (one channel, e.g. log Y).
    rows : array_like of int, shape (s,)
        The measured angle pairs (distinct).
    measured : ndarray, shape (s, m)
        Their values, row i of ``measured`` for angle pair ``rows[i]``.
    method : {"pinv", "tikhonov", "map"}
        ``pinv``: eq. (1), ``U (M U)^+ B~``; refuses a singular M U.
        ``tikhonov``: ``min ||M U X - B~||^2 + lambda ||X||^2``.
        ``map``: posterior mean under a Gaussian prior on the coefficients with
        variances proportional to the basis' squared singular values.
    lam : float, "gcv" or "lcurve"
        Tikhonov's lambda, or the rule that picks it: generalised
        cross-validation (default) or the corner of the L-curve.
    S : ndarray, shape (k,), optional
        Singular values for ``map`` when U is a plain matrix.
    noise_var, prior_var : optional
        ``map``: measurement noise variance and prior variances (k,) of the
        coefficients, given together: the closed-form posterior mean with
        those. Neither given: prior variances ``c S^2`` and noise variance
        ``c alpha``, with c and alpha maximising the marginal likelihood of the
        measured data.
    rcond : float, optional
        ``pinv``: relative singular value below which M U counts as singular
        (default ``max(s, k) * eps(float32)``).
    out : ndarray, shape (n, m), optional
        Where to write (e.g. a memmap); written one column block at a time.
    sampling : Sampling, optional
        The data's sampling; must equal the basis' own when U is a Basis.
    return_info : bool
        Also return a dict of what was chosen (lambda, alpha, kappa).

    Returns
    -------
    ndarray, shape (n, m), float32
        (and the info dict when ``return_info``)

    Raises
    ------
    AcquisitionError
        Singular M U for ``pinv``, NaN/Inf measurements, repeated rows, bad parameters.
    ShapeError
        Shapes that do not fit.
    SamplingError
        A basis from another sampling, rows out of range.
    """
    if method not in RECONSTRUCT_METHODS:
        raise AcquisitionError(f"unknown reconstruction method {method!r}; choose one of {RECONSTRUCT_METHODS}")
    U64, S_b, bsamp = _basis_parts(U)
    _check_sampling(bsamp, sampling, "the measured data")
    n, k = U64.shape
    rows = _check_rows(rows, n)
    measured = _check_measured(measured, rows)
    tau = None
    if method == "map" and prior_var is None:
        tau = S_b if S is None else np.asarray(S, dtype=np.float64)
        if tau is not None and (tau.shape != (k,) or not (tau > 0).all()):
            raise AcquisitionError(f"singular values must be {k} positive numbers, got shape {tau.shape}")
    P, info = _solve_operator(U64[rows], measured, method, tau=tau, lam=lam, noise_var=noise_var,
                              prior_var=prior_var, rcond=rcond)
    m = measured.shape[1]
    if out is None:
        out = np.empty((n, m), dtype=np.float32)
    elif out.shape != (n, m):
        raise ShapeError(f"out must have shape ({n}, {m}), got {out.shape}")
    U32 = np.asarray(U.U if isinstance(U, Basis) else U, dtype=np.float32)
    P32 = P.astype(np.float32)
    for cols in column_blocks(n, m):
        out[:, cols] = U32 @ (P32 @ np.asarray(measured[:, cols], dtype=np.float32))
    return (out, info) if return_info else out


def _same_directions(a: Sampling, b: Sampling) -> bool:
    return a.n == b.n and np.allclose(a.light, b.light, atol=1e-6) and np.allclose(a.view, b.view, atol=1e-6)


def reconstruct_btf(bases: Basis | Mapping[str, Basis], rows, measured: Btf, method: str = "pinv",
                    **options) -> Btf:
    """A whole BTF from a BTF of its measured images, channel by channel.

    Parameters
    ----------
    bases : Basis or mapping channel -> Basis
        One basis per channel of the bases' colour model (the paper's: log Y,
        U/Y, V/Y); all on one sampling.
    rows : array_like of int, shape (s,)
        The measured angle pairs of the bases' sampling.
    measured : Btf
        The s measured images; its directions must be those of ``rows``.
    method, **options
        As for :func:`reconstruct` (``lam``, ``noise_var``, ...).

    Returns
    -------
    Btf
        On the bases' sampling, in their colour model.
    """
    if isinstance(bases, Basis):
        bases = {bases.channel: bases}
    bases = dict(bases)
    if not bases:
        raise AcquisitionError("reconstruct_btf needs at least one basis")
    first = next(iter(bases.values()))
    samp, cmodel = first.sampling, first.color_model
    for ch, b in bases.items():
        if b.channel != ch:
            raise AcquisitionError(f"the basis given for channel {ch!r} models channel {b.channel!r}")
        _check_sampling(samp, b.sampling, f"the basis of channel {ch!r}")
        if b.color_model != cmodel:
            raise AcquisitionError(f"bases of colour models {cmodel!r} and {b.color_model!r} mixed")
    rows = _check_rows(rows, samp.n)
    if measured.n != rows.size:
        raise ShapeError(f"the measured BTF has {measured.n} images for {rows.size} planned rows")
    if not _same_directions(measured.sampling, samp.subset(rows)):
        raise SamplingError("the measured BTF's directions are not those of the planned rows of the bases' "
                            f"sampling {samp.name!r}")
    data = measured.to_color_model(cmodel) if measured.color_model != "custom" else measured
    missing = [ch for ch in data.channels if ch not in bases]
    if missing:
        raise AcquisitionError(f"no basis for channel(s) {missing}; bases given for {sorted(bases)}")
    out = np.empty((len(data.channels), samp.n, measured.m), dtype=np.float32)
    for i, ch in enumerate(data.channels):
        reconstruct(bases[ch], rows, data.matrix(ch), method, out=out[i], **options)
    return Btf(out, samp, measured.shape, color_model=data.color_model, channels=data.channels,
               name=f"{measured.name}[sparse-{method}]", meta={**measured.meta, "sparse_rows": rows.tolist()})


# -- naive baseline -----------------------------------------------------------------------------------------

def nearest_fill(sampling: Sampling, rows, measured) -> np.ndarray:
    """Every image copied from the nearest measured angle pair (the naive baseline).

    Distance between pairs: the sum of squared chord lengths of both
    directions, as :meth:`Sampling.nearest`.

    Parameters
    ----------
    sampling : Sampling
        The full sampling (n pairs).
    rows : array_like of int, shape (s,)
    measured : ndarray, shape (s, m) or (C, s, m)

    Returns
    -------
    ndarray, shape (n, m) or (C, n, m)
    """
    rows = _check_rows(rows, sampling.n)
    measured = np.asarray(measured)
    flat = measured if measured.ndim == 2 else measured.reshape(-1, *measured.shape[-2:])[0]
    _check_measured(flat, rows)
    if measured.ndim == 3:
        for c in range(1, measured.shape[0]):
            _check_measured(measured[c], rows)
    L, V = sampling.light[rows], sampling.view[rows]
    source = np.empty(sampling.n, dtype=np.int64)
    step = max(1, (1 << 22) // rows.size)
    for r0 in range(0, sampling.n, step):
        sl = slice(r0, min(sampling.n, r0 + step))
        d = (((sampling.light[sl, None, :] - L[None]) ** 2).sum(-1)
             + ((sampling.view[sl, None, :] - V[None]) ** 2).sum(-1))
        source[sl] = np.argmin(d, axis=1)
    return measured[..., source, :]


# -- apparent BTFs ------------------------------------------------------------------------------------------

PATCH = 3


@dataclass
class PatchModel:
    """Affine models of 3 x 3 texel patches, one per cluster (an apparent BTF).

    A patch is the 9 coefficient vectors (over the per-texel basis U) of its
    texels, row-major within the patch: a vector of length 9 k. Cluster c
    models it as ``mean[c] + W[c] y``.

    Attributes
    ----------
    U : ndarray, shape (n, k), float32
        Per-texel ABRDF basis.
    mean : ndarray, shape (C, 9 k), float64
    W : list of ndarray, each (9 k, q_c), float64
        Orthonormal columns, q_c <= q.
    sampling : Sampling or None
    """

    U: np.ndarray
    mean: np.ndarray
    W: list
    sampling: Sampling | None = None

    @property
    def clusters(self) -> int:
        return self.mean.shape[0]

    @property
    def k(self) -> int:
        return self.U.shape[1]


def _patches(X: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """All overlapping 3 x 3 patches of a coefficient image: (P, 9, k), P = (h - 2)(w - 2)."""
    h, w = shape
    k = X.shape[0]
    cube = X.reshape(k, h, w)
    win = np.lib.stride_tricks.sliding_window_view(cube, (PATCH, PATCH), axis=(1, 2))  # (k, h-2, w-2, 3, 3)
    return np.ascontiguousarray(win.transpose(1, 2, 3, 4, 0)).reshape(-1, PATCH * PATCH, k)


def _check_patch_shape(shape) -> tuple[int, int]:
    h, w = (int(v) for v in shape)
    if h < PATCH or w < PATCH:
        raise ShapeError(f"3 x 3 patches need a sample of at least 3 x 3 texels, got {h} x {w}")
    return h, w


def train_patches(U, training: Sequence[tuple[np.ndarray, tuple[int, int]]], *, clusters: int = 8,
                  q: int = 16, cluster_dims: int = 16, rng=0) -> PatchModel:
    """Fit an apparent BTF: k-means clusters of 3 x 3 patches, an affine model per cluster.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
        Per-texel basis the patches are coded over.
    training : sequence of (B, (h, w))
        Training matrices (n, h w) of one channel with their spatial shapes.
    clusters : int
        Number of clusters C.
    q : int
        Dimension of each cluster's model (capped by its patch count - 1).
    cluster_dims : int
        Leading coefficients per texel used for the clustering (9 x this
        features; the leading basis vectors carry most of the energy).
    rng : seed of k-means.

    Returns
    -------
    PatchModel
    """
    from ..compare import kmeans

    U64, _, bsamp = _basis_parts(U)
    n, k = U64.shape
    U32 = U64.astype(np.float32)
    feats = []
    for B, shape in training:
        B = np.asarray(B)
        if B.ndim != 2 or B.shape[0] != n:
            raise ShapeError(f"training matrix of shape {B.shape} does not fit a basis with {n} rows")
        h, w = _check_patch_shape(shape)
        if B.shape[1] != h * w:
            raise ShapeError(f"training matrix has {B.shape[1]} columns for a {h} x {w} sample")
        X = (B.T.astype(np.float32) @ U32).T.astype(np.float64)
        feats.append(_patches(X, (h, w)).reshape(-1, PATCH * PATCH * k))
    if not feats:
        raise ShapeError("train_patches needs at least one training matrix")
    Z = np.vstack(feats)  # (P, 9k)
    cd = min(cluster_dims, k)
    lead = Z.reshape(-1, PATCH * PATCH, k)[:, :, :cd].reshape(Z.shape[0], -1)
    if not 1 <= clusters <= Z.shape[0]:
        raise ShapeError(f"cannot make {clusters} clusters of {Z.shape[0]} training patches")
    _, labels = kmeans(lead.T, clusters, rng=rng)
    means, Ws = [], []
    for c in range(clusters):
        Zc = Z[labels == c]
        if Zc.shape[0] == 0:
            continue  # k-means may leave a cluster empty; it has no model
        mu = Zc.mean(axis=0)
        qc = min(q, Zc.shape[0] - 1)
        if qc > 0:
            _, sv, Vt = np.linalg.svd(Zc - mu, full_matrices=False)
            qc = int(min(qc, np.count_nonzero(sv > sv[0] * 1e-9)))
            Ws.append(Vt[:qc].T)
        else:
            Ws.append(np.zeros((Z.shape[1], 0)))
        means.append(mu)
    return PatchModel(U32, np.array(means), Ws, bsamp)


def reconstruct_patches(model: PatchModel, rows, measured, shape: tuple[int, int], *,
                        return_labels: bool = False, chunk: int | None = None):
    """Sparse reconstruction with an apparent BTF (den Brok et al. 2014).

    For each 3 x 3 patch of the sample, every cluster's affine model is
    fitted to the patch's measured values by least squares; the cluster with
    the smallest residual wins. Each texel's coefficients are the average over
    the patches covering it, and ``B = U X``.

    Parameters
    ----------
    model : PatchModel
    rows : array_like of int, shape (s,)
    measured : ndarray, shape (s, m)
    shape : (h, w)
        Spatial shape, h w = m, both >= 3.
    return_labels : bool
        Also return the chosen cluster of each patch, shape (h - 2, w - 2).
    chunk : int, optional
        Patches solved at once (bounded memory).

    Returns
    -------
    ndarray, shape (n, m), float32
    """
    n, k = model.U.shape
    rows = _check_rows(rows, n)
    measured = _check_measured(measured, rows)
    h, w = _check_patch_shape(shape)
    if measured.shape[1] != h * w:
        raise ShapeError(f"measured values have {measured.shape[1]} columns for a {h} x {w} sample")
    s = rows.size
    MU = model.U[rows].astype(np.float64)  # (s, k)
    # per cluster: the patch model seen through the measurement, (9 s, q_c), and its pseudo-inverse
    ops = []
    for c in range(model.clusters):
        Wc = model.W[c].reshape(PATCH * PATCH, k, -1)
        Ac = np.einsum("sk,tkq->tsq", MU, Wc).reshape(PATCH * PATCH * s, -1)
        mc = (model.mean[c].reshape(PATCH * PATCH, k) @ MU.T).reshape(-1)
        if Ac.shape[1]:
            Q, R = np.linalg.qr(Ac)
            ok = np.abs(np.diag(R)) > np.abs(R).max() * max(Ac.shape) * _EPS32
            Q = Q[:, ok]
            pinv = np.linalg.pinv(Ac)
        else:
            Q, pinv = np.zeros((Ac.shape[0], 0)), np.zeros((0, Ac.shape[0]))
        ops.append((Q, pinv, mc))
    bp = _patches(measured.astype(np.float64), (h, w)).reshape(-1, PATCH * PATCH * s)  # (P, 9 s)
    P = bp.shape[0]
    chunk = chunk or max(1, (1 << 22) // (PATCH * PATCH * max(s, k)))
    sums = np.zeros((k, h, w))
    counts = np.zeros((h, w))
    labels = np.empty(P, dtype=np.int64)
    py, px = np.divmod(np.arange(P), w - PATCH + 1)
    for p0 in range(0, P, chunk):
        sl = slice(p0, min(P, p0 + chunk))
        b = bp[sl]
        best = np.full(b.shape[0], np.inf)
        for c, (Q, _, mc) in enumerate(ops):
            r = b - mc
            proj = r @ Q
            res = np.einsum("ij,ij->i", r, r) - np.einsum("ij,ij->i", proj, proj)
            better = res < best
            best[better] = res[better]
            labels[sl][better] = c
        for c in np.unique(labels[sl]):
            idx = np.flatnonzero(labels[sl] == c) + p0
            _, pinv, mc = ops[c]
            y = (bp[idx] - mc) @ pinv.T  # (|idx|, q_c)
            Xp = (model.mean[c][None] + y @ model.W[c].T).reshape(-1, PATCH, PATCH, k)
            for dy in range(PATCH):
                for dx in range(PATCH):
                    np.add.at(sums.transpose(1, 2, 0), (py[idx] + dy, px[idx] + dx), Xp[:, dy, dx])
                    np.add.at(counts, (py[idx] + dy, px[idx] + dx), 1.0)
    X = (sums / counts[None]).reshape(k, h * w).astype(np.float32)
    out = np.empty((n, h * w), dtype=np.float32)
    for cols in column_blocks(n, h * w):
        out[:, cols] = model.U @ X[:, cols]
    return (out, labels.reshape(h - 2, w - 2)) if return_labels else out
