"""The SVD algorithms of linbtf, written once against the pass interface.

Each function takes a provider ``op`` of :class:`~linbtf.linalg.passes.Passes`
over a matrix A (r x M, r <= M) and returns the leading k singular triplets
``(U, S, V)`` of A with U (r, k), S (k,) float64 and V (M, k) a NumPy array:
the right factor as columns, linbtf's one orientation. Signs are not fixed
here (the entry points apply :func:`~linbtf.linalg.kernels.svd_flip` after
undoing a provider's transposition).

``randomized_svd``
    Halko, Martinsson and Tropp (2011), Algorithm 4.4: a Gaussian sketch and q
    power iterations, re-orthonormalised after every product (without it
    float32 loses everything below eps^(1/(2q+1)) sigma_1). The long-side
    product Z = A^T Q is orthonormalised through its float64 Gram matrix,
    whose eigenvalues are the squared singular values of Q^T A, the current
    rank-l model: its rank-k error comes free, so ``power_iters="auto"``
    stops as soon as another iteration no longer pays (2q + 2 passes).
``gram_svd``
    Eigenvectors of ``A A^T`` accumulated over column blocks in float64
    (one pass), then the right factor from Z = A^T U and the small SVD of
    U^T A (the paper's re-factorisation, DESIGN.md 2.3; a second pass): V is
    orthonormal without dividing by S, which would amplify float32 round-off
    by sigma_1 / sigma_i. Exact for the leading components; it loses those
    below about sqrt(eps_64) sigma_1.
``empca``
    Roweis' EM-PCA (1998): alternating least squares, two passes per
    iteration; with a masked provider, missing entries are imputed from the
    current model at each iteration (EM for missing data).
``adaptive_randomized_svd``
    The rank grows block by block until the estimated relative error meets
    ``tol`` (Martinsson and Voronin 2016, randQB_EI); in-memory providers.

References
----------
.. [1] Halko, Martinsson, Tropp, SIAM Review 53(2), 2011.
.. [2] Martinsson, Voronin, SIAM J. Sci. Comput. 38(5), 2016.
.. [3] Roweis, "EM algorithms for PCA and SPCA", NIPS 10, 1998.
.. [4] den Brok, Weinmann, Klein, "Linear models for material BTFs and
   possible applications", MAM 2015, section 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import (MAX_POWER_ITERS, check_power_iters, converged, gram_orthonormalizer, orthonormalize,
                      rank_k_error, sketch_rows, sketch_width, small_svd, top_eigh)

__all__ = ["range_finder", "randomized_svd", "gram_svd", "empca", "adaptive_randomized_svd", "Range"]


@dataclass
class Range:
    """What :func:`range_finder` found: A ~ Q Q^T A = Q M^T P^T.

    Attributes
    ----------
    Q : ndarray, shape (r, l)
        Orthonormal basis of the range of A.
    P : long array, shape (M, l)
        Z = A^T Q = P M with P orthonormal to eps cond(Z) (provider-owned).
    M : ndarray, shape (l, l), float64
    norm2 : float
        ||A||^2.
    """

    Q: np.ndarray
    P: object
    M: np.ndarray
    norm2: float


def _orth_short(op):
    """The provider's orthonormalisation of short-side arrays (an optional hook), else the kernel's."""
    return getattr(op, "orthonormalize_short", orthonormalize)


def _orth_long(op, Z, G):
    """Z = P M for a long array Z with Gram G: the Gram variant, Householder where Z is rank deficient."""
    orth = gram_orthonormalizer(G)
    if orth is None:
        P, M = op.qr(Z)
        return P, M, np.linalg.svd(M, compute_uv=False)
    C, M, s = orth
    return op.apply(Z, C), M, s


def range_finder(op, k: int, l: int, *, power_iters="auto", seed: int = 0) -> Range:
    """Halko et al.'s randomized range finder with re-orthonormalised power iterations.

    Parameters
    ----------
    op : Passes
        The data, A of shape (r, M).
    k : int
        Target rank: the automatic stop watches the rank-k error.
    l : int
        Sketch width k + p, at most r.
    power_iters : int or "auto"
        q power iterations (2q + 2 passes in all with the final factors);
        ``"auto"`` stops when the predicted remaining decrease of the rank-k
        error is below :data:`~linbtf.linalg.kernels.AUTO_POWER_RTOL` (0.6 %)
        of it, after at most :data:`~linbtf.linalg.kernels.MAX_POWER_ITERS`.
    seed : int
        Seed of the sketch (:func:`~linbtf.linalg.kernels.sketch_rows`).

    Returns
    -------
    Range
        ``op.info.history`` holds the rank-k error estimate after each
        orthonormalisation and ``op.info.power_iters`` the iterations run.
    """
    power_iters = check_power_iters(power_iters)
    auto = power_iters == "auto"
    q_max = MAX_POWER_ITERS if auto else power_iters
    info = op.info
    orth = _orth_short(op)
    Y, norm2 = op.sketch(l, seed)
    Q, _ = orth(Y)
    del Y
    it = 0
    while True:
        Z, G = op.rmatmul(Q)
        P, M, s = _orth_long(op, Z, G)
        del Z
        err = rank_k_error(s, k, norm2)
        info.history.append(err)
        info.error_estimate = err
        if it >= q_max or (auto and converged(info.history)):
            break
        Q, _ = orth(op.matmul(P))
        del P  # the next Z replaces it
        it += 1
    info.power_iters = it
    return Range(Q, P, M, norm2)


def _factors(op, rng_: Range, k: int):
    """U, S, V of Q Q^T A from a range: the small SVD of (P2 M2 M)^T = Q^T A.

    P is orthonormal only to eps cond(Z); a second Gram step (no pass over A)
    makes P2 = P C2 (P = P2 M2) orthonormal to rounding, then
    ``Q^T A = (M2 M)^T P2^T`` and its small SVD give the factors.
    """
    P, M2, _ = _orth_long(op, rng_.P, op.gram(rng_.P))
    W, S, Vmt = small_svd((M2 @ rng_.M).T)
    U = rng_.Q @ W[:, :k].astype(rng_.Q.dtype)
    V = op.to_array(op.apply(P, Vmt[:k].T))
    return U, S[:k], V


def randomized_svd(op, k: int, *, oversample: int | None = None, power_iters="auto", seed: int = 0):
    """Rank-k randomized SVD of a provider's matrix (Halko et al. 2011, Algorithm 4.4).

    Parameters
    ----------
    op : Passes
        A of shape (r, M).
    k : int
        Rank, checked by the caller.
    oversample : int, optional
        p (default :func:`~linbtf.linalg.kernels.default_oversample`).
    power_iters : int or "auto"
    seed : int

    Returns
    -------
    U : ndarray, shape (r, k)
    S : ndarray, shape (k,), float64
    V : ndarray, shape (M, k)
    norm2 : float
        ||A||^2 (float64 sums of the provider).
    """
    l = sketch_width(k, op.shape[0], oversample=oversample)
    found = range_finder(op, k, l, power_iters=power_iters, seed=seed)
    return (*_factors(op, found, k), found.norm2)


def gram_svd(op, k: int, *, factors: str = "USV"):
    """Rank-k SVD from the eigenvectors of the float64 Gram matrix A A^T (one or two passes).

    Parameters
    ----------
    op : Passes
    k : int
    factors : {"USV", "US"}
        ``"US"`` skips the second pass and returns V = None (what training a
        common basis needs).

    Returns
    -------
    U, S, V, norm2
        As :func:`randomized_svd`.
    """
    G, norm2 = op.gram_matrix()
    w, U = top_eigh(G, k, overwrite=True)
    del G
    op.info.error_estimate = rank_k_error(np.sqrt(w), k, norm2)
    U = U.astype(op.dtype)
    if factors == "US":
        return U, np.sqrt(w), None, norm2
    Z, Gz = op.rmatmul(U)                        # Z = A^T U = P M: U^T A = M^T P^T
    P, M, _ = _orth_long(op, Z, Gz)
    return (*_factors(op, Range(U, P, M, norm2), k), norm2)


def empca(op, k: int, *, max_iter: int | None = None, rtol: float = 1e-6, seed: int = 0):
    """Roweis' EM-PCA: ``C <- orth(A (C^T A)^T)``, two passes per iteration.

    With the loadings C kept orthonormal, the E-step ``X = (C^T C)^-1 C^T A``
    is ``C^T A`` and the M-step ``C = A X^T (X X^T)^-1`` spans the same space
    as ``A X^T``. With a masked provider (``op.masked``), unobserved entries
    are replaced by the model ``C X`` after every E-step.

    Parameters
    ----------
    op : Passes
    k : int
    max_iter : int, optional
        Default 100, 500 with a mask.
    rtol : float
        Stop when the error changes by less than this fraction of it.
    seed : int

    Returns
    -------
    U, S, V, norm2
        As :func:`randomized_svd`.
    """
    masked = getattr(op, "masked", False)
    max_iter = max_iter or (500 if masked else 100)
    info = op.info
    orth = _orth_short(op)
    C, _ = orth(sketch_rows(seed, 0, op.shape[0], k, dtype=op.dtype))
    norm2 = op.norm2()
    prev, it = np.inf, 0
    while True:
        Z, G = op.rmatmul(C)                          # E-step: Z = X^T = A^T C
        if masked:
            err = op.impute(C, op.to_array(Z))
        else:
            # C orthonormal: ||A - C C^T A||^2 = ||A||^2 - ||X||^2.
            err = float(np.sqrt(max(norm2 - float(np.trace(G)), 0.0) / norm2)) if norm2 > 0 else 0.0
        info.history.append(err)
        if abs(prev - err) <= rtol * max(err, 1e-30) or it >= max_iter:
            break
        prev = err
        C, _ = orth(op.matmul(Z))                     # M-step
        it += 1
    info.power_iters = it
    info.error_estimate = err
    Z, G = op.rmatmul(C)
    P, M, _ = _orth_long(op, Z, G)
    U, S, V = _factors(op, Range(C, P, M, norm2), k)
    return U, S, V, norm2


def adaptive_randomized_svd(op, k_max: int, *, tol: float, block: int | None = None, power_iters=1,
                            seed: int = 0):
    """Blocked adaptive range finder (randQB_EI): grow Q until ``||A - Q Q^T A|| <= tol ||A||``.

    Needs a provider whose long arrays are NumPy arrays (the in-memory one):
    the basis so far, ``Bs = Q^T A``, is kept as a (k, M) array.

    Parameters
    ----------
    op : ArrayPasses
    k_max : int
        Largest rank allowed.
    tol : float
        Target relative Frobenius error, in (0, 1).
    block : int, optional
        Columns added per step (default between 16 and 128).
    power_iters : int or "auto"
        Power iterations per block ("auto" means 1 here).
    seed : int

    Returns
    -------
    U, S, V, norm2
        The smallest rank of the computed factorisation whose estimated error
        meets ``tol``; ``op.info.error_estimate`` is that estimate.
    """
    r, M = op.shape
    info = op.info
    b = block or max(16, min(128, k_max // 4 or 16))
    q = 1 if power_iters == "auto" else check_power_iters(power_iters)
    dtype = op.dtype
    Qs, Bs = np.zeros((r, 0), dtype), np.zeros((0, M), dtype)
    norm2 = op.norm2()
    energy, target = norm2, tol**2 * norm2
    step = 0
    while energy > target and Qs.shape[1] < k_max:
        bi = min(b, k_max - Qs.shape[1])
        omega = sketch_rows(seed + step, 0, M, bi, dtype=dtype)
        Y = op.matmul(omega)
        Y = Y - Qs @ (Bs @ omega)
        for _ in range(q):
            Z = orthonormalize(op.rmatmul(orthonormalize(Y)[0])[0] - Bs.T @ (Qs.T @ Y))[0]
            Y = op.matmul(Z) - Qs @ (Bs @ Z)
        Qi = orthonormalize(Y)[0]
        Qi = orthonormalize(Qi - Qs @ (Qs.T @ Qi))[0]  # re-orthogonalise against the basis so far
        Bi = op.rmatmul(Qi)[0].T
        Qs, Bs = np.hstack([Qs, Qi]), np.vstack([Bs, Bi])
        energy -= float(np.sum(np.asarray(Bi, np.float64) ** 2))
        info.history.append(float(np.sqrt(max(energy, 0) / norm2)))
        step += 1
    Ub, S, Vt = small_svd(Bs)
    # Smallest rank of the computed factorisation whose estimated error meets tol.
    tail = norm2 - np.cumsum(np.asarray(S, np.float64) ** 2)
    ok = np.flatnonzero(tail <= target)
    k = int(ok[0]) + 1 if ok.size else S.size
    info.error_estimate = float(np.sqrt(max(tail[k - 1], 0) / norm2))
    info.power_iters = q
    return Qs @ Ub[:, :k], S[:k], np.ascontiguousarray(Vt[:k].T), norm2
