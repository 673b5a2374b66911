"""Orthonormalising the short-side arrays of the SVD from their float64 Gram matrix (Cholesky-QR2 style).

The randomized range finder re-orthonormalises an (r x l) product Y = A P
after every pass (:func:`linbtf.linalg.algorithms.range_finder`). Householder
QR (LAPACK geqrf + orgqr) does that in BLAS-2 panels: on the 16,384 x 153
products of the ubo2014 benchmark matrix it took 30-45 % of linbtf's time
(BENCHMARKS.md, issue 16). :func:`gram_qr` does it with two GEMM-shaped
products instead, as CholeskyQR2 does (Fukaya et al. 2020), with the
eigendecomposition of the l x l Gram matrix in place of its Cholesky factor
(:func:`linbtf.linalg.kernels.gram_orthonormalizer`, which also gives Y's
singular values):

1. ``G = Y^T Y`` in float64 (exact products of float32 entries), ``G = W w W^T``;
2. ``Q = Y C`` with ``C = W w^-1/2``, applied in float64 and rounded once to
   Y's dtype. Q's loss of orthonormality is then about ``eps_64 cond(Y)^2``
   plus one rounding: below float32's eps for cond(Y) up to about 10^4;
3. where Y is worse conditioned than that, the same step once more on Q
   (now of condition near 1) makes it orthonormal to rounding;
4. where Y is numerically rank deficient (``w_min <= 1e-13 w_max``, the
   Gram's own limit, :data:`~linbtf.linalg.kernels.RANK_DEFICIENT_RTOL`),
   Householder QR, which is robust for any Y.

span(Q) = span(Y) to rounding in every case, and R (``Y = Q R``, not
triangular) is returned as Householder's would be. The backend supplies the
two products (:meth:`Backend.short_gram`, :meth:`Backend.short_apply`), so
that torch runs them with its BLAS or on its device.

References
----------
.. [1] Fukaya, Kannan, Nakatsukasa, Yamamoto, Yanagisawa, "Shifted Cholesky
   QR for computing the QR factorization of ill-conditioned matrices", SIAM
   J. Sci. Comput. 42(1), 2020.
.. [2] Yamamoto, Nakatsukasa, Yanagisawa, Fukaya, "Roundoff error analysis of
   the CholeskyQR2 algorithm", ETNA 44, 2015.
"""

from __future__ import annotations

import numpy as np

from ..kernels import gram_orthonormalizer, orthonormalize

__all__ = ["gram_qr", "ONE_STEP_COND"]

#: Largest condition number of Y for which one float64 step leaves Q orthonormal to float32
#: rounding: eps_64 cond^2 <= eps_32 / 8, i.e. cond <= sqrt(2^-23 / 2^-52 / 8) ~ 8,200.
ONE_STEP_COND = float(np.sqrt(np.finfo(np.float32).eps / np.finfo(np.float64).eps / 8))


def gram_qr(backend, Y: np.ndarray, *, values: bool = False):
    """Q with orthonormal columns spanning Y, and R with Y = Q R, from Y's float64 Gram matrix.

    Parameters
    ----------
    backend : Backend
        Runs the two products (:meth:`~linbtf.linalg.backends.Backend.short_gram`,
        :meth:`~linbtf.linalg.backends.Backend.short_apply`).
    Y : ndarray, shape (r, l), r >= l
        float32 or float64; not modified.
    values : bool
        Also return Y's singular values (those of R): from the eigenvalues
        of the Gram matrix, which the orthonormalisation computes anyway.

    Returns
    -------
    Q : ndarray, shape (r, l), Y's dtype
        Orthonormal to the dtype's rounding.
    R : ndarray, shape (l, l), float64
        ``Y = Q R`` (not triangular: see the module notes).
    s : ndarray, shape (l,), float64
        With ``values``: Y's singular values, descending.
    """
    Y = np.asarray(Y)
    if Y.shape[1] == 0 or Y.shape[0] < Y.shape[1]:
        return _with_values(orthonormalize(Y), values)
    orth = gram_orthonormalizer(backend.short_gram(Y))
    if orth is None:  # numerically rank deficient: Householder
        return _with_values(orthonormalize(Y), values)
    C, R, s = orth
    Q = backend.short_apply(Y, C)
    if s[0] > ONE_STEP_COND * s[-1] or Y.dtype == np.float64:
        # float64 data: one step leaves eps_64 cond^2, above float64's rounding; float32 data past
        # ONE_STEP_COND likewise. Q is now of condition ~1: a second step makes it orthonormal.
        again = gram_orthonormalizer(backend.short_gram(Q))
        if again is None:
            return _with_values(orthonormalize(Y), values)
        C2, R2, _ = again
        Q = backend.short_apply(Q, C2)
        R = R2 @ R
    return (Q, R, s) if values else (Q, R)


def _with_values(qr, values: bool):
    """Householder's (Q, R), with R's singular values where asked for."""
    return (*qr, np.linalg.svd(qr[1], compute_uv=False)) if values else qr
