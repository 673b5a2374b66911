"""Truncated SVD of BTF matrices.

``truncated_svd(B, k)`` returns the leading k singular triplets. This release
implements the exact LAPACK path, the reference every faster backend is tested
against; the fast backends (Gram, randomized, EM-PCA) plug in through
``method`` (DESIGN.md section 2.1).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import ShapeError

__all__ = ["truncated_svd", "METHODS"]

METHODS = ("exact",)


def _exact(B: np.ndarray, k: int):
    try:
        U, S, Vt = scipy.linalg.svd(B, full_matrices=False, lapack_driver="gesdd", check_finite=False)
    except np.linalg.LinAlgError:
        # gesdd's divide and conquer occasionally fails to converge; gesvd is slower but robust.
        U, S, Vt = scipy.linalg.svd(B, full_matrices=False, lapack_driver="gesvd", check_finite=False)
    return U[:, :k], S[:k], Vt[:k], S


def truncated_svd(B, k: int, method: str = "exact", *, return_spectrum: bool = False):
    """Leading ``k`` singular triplets of ``B``.

    Parameters
    ----------
    B : array_like, shape (n, m)
        float32 stays float32; other real types are computed in float64.
    k : int
        Rank, ``1 <= k <= min(n, m)``.
    method : {"exact"}
        ``"exact"``: LAPACK divide and conquer (gesdd, falling back to gesvd).
    return_spectrum : bool
        Also return every singular value the method computed (for ``exact``:
        all ``min(n, m)``), which gives the error of every rank for free.

    Returns
    -------
    U : ndarray, shape (n, k)
        Orthonormal columns.
    S : ndarray, shape (k,)
        Descending, non-negative.
    Vt : ndarray, shape (k, m)
        Orthonormal rows.
    spectrum : ndarray, shape (r,)
        Only with ``return_spectrum``.

    References
    ----------
    .. [1] Eckart, Young, "The approximation of one matrix by another of lower
       rank", Psychometrika 1(3), 1936.
    """
    B = np.asarray(B)
    if B.ndim != 2:
        raise ShapeError(f"truncated_svd needs a matrix, got shape {B.shape}")
    if B.dtype != np.float32:
        B = B.astype(np.float64)
    if not np.all(np.isfinite(B)):
        raise ShapeError("truncated_svd: the matrix holds NaN or Inf")
    r = min(B.shape)
    if not isinstance(k, (int, np.integer)) or not 1 <= k <= r:
        raise ShapeError(f"rank k must be an integer in [1, {r}] for a {B.shape} matrix, got {k!r}")
    if method not in METHODS:
        raise ValueError(f"unknown SVD method {method!r}; available: {METHODS}")
    U, S, Vt, spectrum = _exact(B, int(k))
    out = (np.ascontiguousarray(U), np.ascontiguousarray(S), np.ascontiguousarray(Vt))
    return (*out, spectrum) if return_spectrum else out
