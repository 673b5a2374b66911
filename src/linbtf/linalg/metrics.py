"""Error metrics of low-rank models: relative Frobenius error, per-row errors, PSNR.

All sums are accumulated in float64 over column blocks, so a float32 BTF of any
width is measured in bounded memory and without float32 round-off in the sums.
"""

from __future__ import annotations

import numpy as np

from ..errors import ArgumentError, ShapeError
from . import kernels
from .kernels import column_blocks, frobenius_norm2, sum_of_squares  # noqa: F401 - frobenius_norm2 re-exported

__all__ = ["relative_error", "relative_difference", "row_errors", "frobenius_norm2", "psnr", "rank_for_error"]


def _check_factors(B: np.ndarray, U: np.ndarray, S: np.ndarray, V: np.ndarray) -> None:
    n, m = B.shape
    k = S.shape[0]
    if U.shape != (n, k) or V.shape != (m, k) or S.ndim != 1:
        raise ShapeError(
            f"factors do not fit B {B.shape}: U {U.shape}, S {S.shape}, V {V.shape} "
            f"(expected U ({n}, k), S (k,), V ({m}, k))"
        )


def _residual_blocks(B, U, S, V):
    """Yield (B block, residual block) in float64, one column block at a time."""
    B = np.asarray(B)
    _check_factors(B, U, S, V)
    US = np.asarray(U, dtype=np.float64) * np.asarray(S, dtype=np.float64)
    for cols in column_blocks(*B.shape):
        b = B[:, cols].astype(np.float64)
        r = US @ np.asarray(V[cols], dtype=np.float64).T
        np.subtract(b, r, out=r)
        yield b, r


def relative_error(B, U, S, V) -> float:
    """Relative Frobenius error ``||B - U diag(S) V^T||_F / ||B||_F``, without forming the model.

    Expands ``||B - U S V^T||^2 = ||B||^2 - 2 <U^T B, S V^T> + ||U S V^T||^2``:
    the cross term needs only ``U^T B`` (k x m, one column block at a time,
    in float64), the last term the k x k Gram matrices of ``U S`` and ``V``,
    so no n x m product is ever formed and U, V need not be orthonormal.
    Where the error is so small that the expansion cancels (below 1e-6
    relative), it is recomputed from the explicit residual, blockwise.

    Parameters
    ----------
    B : ndarray, shape (n, m)
    U : ndarray, shape (n, k)
    S : ndarray, shape (k,)
    V : ndarray, shape (m, k)
        The right factor as columns (linbtf's one orientation).

    Returns
    -------
    float
        0 for an exact model; 1 for the zero model. NaN when ``B`` is zero.
    """
    B = np.asarray(B)
    _check_factors(B, U, S, V)
    U64 = np.asarray(U, dtype=np.float64)
    SVt = np.asarray(S, dtype=np.float64)[:, None] * np.asarray(V, dtype=np.float64).T
    norm2 = cross = 0.0
    for cols in column_blocks(*B.shape):
        b = B[:, cols].astype(np.float64)
        norm2 += sum_of_squares(b)
        cross += float(np.vdot(U64.T @ b, SVt[:, cols]))
    # ||U S V^T||^2 = trace(U^T U (S V)(S V)^T)
    model2 = float(np.sum((U64.T @ U64) * (SVt @ SVt.T)))
    if norm2 == 0:
        return float("nan")
    rel2 = (norm2 - 2 * cross + model2) / norm2
    if rel2 < 1e-12:
        return _residual_relative_error(B, U, S, V)
    return float(np.sqrt(rel2))


def _residual_relative_error(B, U, S, V) -> float:
    """The same error from the explicit residual, one float64 column block at a time."""
    num = den = 0.0
    for b, r in _residual_blocks(B, U, S, V):
        num += sum_of_squares(r)
        den += sum_of_squares(b)
    return float(np.sqrt(num / den)) if den > 0 else float("nan")


def relative_difference(reference, estimate) -> float:
    """Relative Frobenius error of an estimate, ``||A - R||_F / ||R||_F``, summed in float64.

    The one home of the relative error of two arrays (a reconstruction, a
    denoised or demultiplexed estimate, a decoded file against its reference);
    :func:`relative_error` is the same measure of a model given by its factors.

    Parameters
    ----------
    reference : array_like, any shape
        R, the reference (the noise-free or measured data).
    estimate : array_like, the same shape
        A.

    Returns
    -------
    float
        0 where they agree; NaN when ``R`` is zero.

    Raises
    ------
    ShapeError
        The shapes differ.
    """
    R, A = np.asarray(reference), np.asarray(estimate)
    if R.shape != A.shape:
        raise ShapeError(f"relative_difference: the estimate has shape {A.shape}, the reference {R.shape}")
    R, A = R.reshape(-1), A.reshape(-1)
    num = den = 0.0
    step = kernels.BLOCK_ENTRIES
    for i in range(0, R.size, step):
        r = R[i : i + step].astype(np.float64)
        num += sum_of_squares(A[i : i + step].astype(np.float64) - r)
        den += sum_of_squares(r)
    return float(np.sqrt(num / den)) if den > 0 else float("nan")


def row_errors(B, U, S, V) -> tuple[np.ndarray, np.ndarray]:
    """Per-row squared residual and squared norm (rows = textures of a BTF).

    Returns
    -------
    residual2 : ndarray, shape (n,), float64
        ``sum_j (B - U S V)_ij^2``
    norm2 : ndarray, shape (n,), float64
        ``sum_j B_ij^2``
    """
    B = np.asarray(B)
    res = np.zeros(B.shape[0])
    nrm = np.zeros(B.shape[0])
    for b, r in _residual_blocks(B, U, S, V):
        r *= r
        b *= b
        res += r.sum(axis=1)
        nrm += b.sum(axis=1)
    return res, nrm


def psnr(mse, peak) -> np.ndarray:
    """Peak signal-to-noise ratio in dB, ``10 log10(peak^2 / mse)``.

    Parameters
    ----------
    mse : float or ndarray
        Mean squared error(s); 0 gives +inf.
    peak : float
        Peak-to-peak range of the reference signal.
    """
    mse = np.asarray(mse, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(float(peak) ** 2 / mse)


def rank_for_error(singular_values, norm2: float, target: float) -> int:
    """Smallest rank whose truncated SVD reaches a relative error <= target.

    Uses Eckart-Young: the rank-k error is ``sqrt(sum_{i>k} s_i^2 / ||B||^2)``,
    so it needs the full spectrum (or ``norm2`` and the leading values).

    Parameters
    ----------
    singular_values : array_like, shape (r,)
        Leading singular values, descending.
    norm2 : float
        Squared Frobenius norm of the matrix.
    target : float
        Relative error to reach, in (0, 1].

    Returns
    -------
    int
        The rank, or ``-1`` if the given values cannot reach the target.
    """
    if not 0 < target <= 1:
        raise ArgumentError(f"target (relative error) must be in (0, 1], got {target}")
    s2 = np.asarray(singular_values, dtype=np.float64) ** 2
    tail = np.maximum(norm2 - np.concatenate([[0.0], np.cumsum(s2)]), 0.0)
    ok = np.flatnonzero(np.sqrt(tail / norm2) <= target)
    return int(ok[0]) if ok.size else -1
