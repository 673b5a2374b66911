"""Condition number and noise gain of a selection M U, and their rank-one updates (for the greedy selection)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["condition_number", "noise_gain"]


def condition_number(A: np.ndarray) -> float:
    """kappa(A) = sigma_max / sigma_min over the min(s, k) singular values of an (s, k) matrix.

    For s < k (fewer measurements than basis vectors) this is the condition of
    the s rows; ``inf`` when A does not have full rank min(s, k).
    """
    sv = np.linalg.svd(np.asarray(A, dtype=np.float64), compute_uv=False)
    return kappa_of(sv, *A.shape)


def kappa_of(sv: np.ndarray, s: int, k: int) -> float:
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
    if not np.isfinite(kappa_of(sv, *A.shape)):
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


def kappa_adding_rows(d: np.ndarray, V: np.ndarray, k: int, cand: np.ndarray) -> np.ndarray:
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


def eig_rows(U: np.ndarray, rows: list[int], G: np.ndarray):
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


def kappa_adding_units(U: np.ndarray, rows: list[int], units: Sequence[np.ndarray]) -> np.ndarray:
    """kappa of ``U[rows + unit]`` for each candidate unit (a group of rows), by SVD."""
    out = np.empty(len(units))
    for i, unit in enumerate(units):
        A = U[np.concatenate([np.asarray(rows, dtype=np.int64), unit])]
        out[i] = condition_number(A)
    return out
