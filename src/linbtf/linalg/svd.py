"""Truncated SVD of BTF matrices: exact, Gram, randomized and EM-PCA backends.

BTF matrices are short and wide (n = 6,561 to 26,136 angle pairs, m = 10^4 to
10^6 texels) and the wanted ranks are large (128 to 2,048). Every backend
returns the leading k singular triplets ``(U, S, Vt)``; a pass over the data
costs one GEMM of (n x m) by (m x l), so the number of passes is the measure
of cost (DESIGN.md section 2.1). Tall matrices are handled as their
transpose, so each backend only ever sees n <= m.

``exact``
    LAPACK divide and conquer (gesdd): the reference.
``gram``
    Eigenvectors of ``B B^T``, accumulated over column blocks in float64, then
    ``Vt = diag(1/S) U^T B``. Two passes, exact for the leading components;
    it loses components below about sqrt(eps_64) sigma_1.
``randomized``
    Halko, Martinsson and Tropp (2011), Algorithm 4.4: a Gaussian sketch and q
    power iterations, re-orthonormalised by QR after every product (without
    it float32 loses everything below eps^(1/(2q+1)) sigma_1). The QR of the
    wide-side product also yields the rank-k error of the current subspace
    for free, so ``power_iters="auto"`` stops as soon as another iteration no
    longer pays (2q + 2 passes). With ``tol=`` the rank grows block by block
    until the estimated relative error is met (Martinsson and Voronin 2016,
    randQB_EI).
``empca``
    Roweis' EM-PCA (1998): alternating least squares, two passes per
    iteration; with ``mask=`` missing entries are imputed from the current
    model at each iteration (EM for missing data), as sparse acquisition
    needs.
``auto``
    Picks by shape, rank and memory: exact for small problems, Gram where the
    n x n Gram matrix is cheap relative to the passes, randomized otherwise.

References
----------
.. [1] Halko, Martinsson, Tropp, "Finding structure with randomness:
   probabilistic algorithms for constructing approximate matrix
   decompositions", SIAM Review 53(2), 2011.
.. [2] Martinsson, Voronin, "A randomized blocked algorithm for efficiently
   computing rank-revealing factorizations of matrices", SIAM J. Sci. Comput.
   38(5), 2016.
.. [3] Roweis, "EM algorithms for PCA and SPCA", NIPS 10, 1998.
.. [4] Eckart, Young, "The approximation of one matrix by another of lower
   rank", Psychometrika 1(3), 1936.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..errors import ShapeError
from ._blocks import column_blocks

__all__ = ["truncated_svd", "plan", "METHODS", "SvdInfo"]

log = logging.getLogger("linbtf.linalg")

METHODS = ("auto", "exact", "gram", "randomized", "empca")

#: Automatic power iterations stop when the predicted remaining decrease of the rank-k error is
#: below this fraction of it. Convergence is geometric: with ratio rho between the last two
#: decreases d, what is left is about d rho / (1 - rho).
AUTO_POWER_RTOL = 6e-3
MAX_POWER_ITERS = 12


@dataclass
class SvdInfo:
    """What a truncated SVD did: the backend, its passes over the data and its timings.

    Attributes
    ----------
    method : str
        The backend that ran (``auto`` resolved).
    reason : str
        Why ``auto`` chose it (empty otherwise).
    passes : int
        Full passes over B (GEMMs with one dimension n x m).
    power_iters : int
        Power (or EM) iterations run.
    rank : int
        Components returned.
    error_estimate : float
        The relative error of the returned rank-k model as the backend
        estimated it (NaN where it has no estimate).
    gemm_seconds : float
        Time spent in the passes over B.
    gemm_flops : float
        Floating-point operations of those passes.
    seconds : float
        Total wall time.
    """

    method: str
    reason: str = ""
    passes: int = 0
    power_iters: int = 0
    rank: int = 0
    error_estimate: float = float("nan")
    gemm_seconds: float = 0.0
    gemm_flops: float = 0.0
    seconds: float = 0.0
    history: list = field(default_factory=list)

    @property
    def gemm_gflops(self) -> float:
        """Rate of the passes over B in GFLOP/s."""
        return self.gemm_flops / self.gemm_seconds / 1e9 if self.gemm_seconds > 0 else float("nan")


class _Passes:
    """Products with B (and B^T) that count passes and time them."""

    def __init__(self, B: np.ndarray, info: SvdInfo):
        self.B = B
        self.info = info

    def _run(self, fn, cols: int):
        t0 = time.perf_counter()
        out = fn()
        self.info.gemm_seconds += time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * self.B.shape[0] * self.B.shape[1] * cols
        self.info.passes += 1
        return out

    def right(self, X: np.ndarray) -> np.ndarray:
        """B @ X, X of shape (m, l)."""
        return self._run(lambda: self.B @ X, X.shape[1])

    def left(self, Q: np.ndarray) -> np.ndarray:
        """B^T @ Q, Q of shape (n, l): computed as (Q^T B)^T, reading B row-major once."""
        return self._run(lambda: (Q.T @ self.B).T, Q.shape[1])


def _as_rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _qr_r(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Householder QR of a tall A: orthonormal Q (A's dtype) and R (float64)."""
    Q, R = scipy.linalg.qr(A, mode="economic", overwrite_a=True, check_finite=False)
    return Q, R.astype(np.float64)


def _qr(A: np.ndarray) -> np.ndarray:
    return _qr_r(A)[0]


def _gram64(A: np.ndarray) -> np.ndarray:
    """``A^T A`` in float64 for a tall A, over row blocks (bounded memory), upper triangle mirrored."""
    from ._blocks import BLOCK_ENTRIES

    l = A.shape[1]
    G = np.zeros((l, l), dtype=np.float64)
    step = max(1, BLOCK_ENTRIES // (4 * l))
    for r0 in range(0, A.shape[0], step):
        blk = np.asarray(A[r0 : r0 + step], dtype=np.float64)
        G += blk.T @ blk  # numpy's syrk path (see _gram_matrix)
    return G


def _gram_orth(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A well-conditioned basis P of span(A) with A = P M, from the float64 Gram matrix; P overwrites A.

    ``A^T A = W diag(w) W^T`` gives ``P = A W diag(w)^-1/2`` and
    ``M = diag(w)^1/2 W^T``; the singular values of A are ``sqrt(w)``, exact to
    float64 rounding of the Gram matrix. P is orthonormal up to
    eps_32 cond(A) (one more call on P makes it orthonormal to float32
    rounding). This costs two GEMM-shaped products, several times less than a
    Householder QR of a 65,536 x 600 matrix. Returns None when A is
    numerically rank deficient (the caller falls back to Householder).
    """
    w, W = scipy.linalg.eigh(_gram64(A), check_finite=False)
    w, W = w[::-1], W[:, ::-1]
    if w[-1] <= 1e-13 * w[0]:
        return None
    sw = np.sqrt(w)
    C = (W / sw).astype(A.dtype)
    # P overwrites A a row block at a time: no second m x l array (the caller owns A).
    step = max(1, (1 << 22) // A.shape[1])
    for r0 in range(0, A.shape[0], step):
        A[r0 : r0 + step] = A[r0 : r0 + step] @ C
    return A, sw[:, None] * W.T, sw


def _svd_small(A: np.ndarray):
    try:
        return scipy.linalg.svd(A, full_matrices=False, lapack_driver="gesdd", check_finite=False)
    except np.linalg.LinAlgError:
        # gesdd's divide and conquer occasionally fails to converge; gesvd is slower but robust.
        return scipy.linalg.svd(A, full_matrices=False, lapack_driver="gesvd", check_finite=False)


def _norm2(B: np.ndarray) -> float:
    """||B||^2 for stopping rules: float32 row sums (memory speed), added up in float64.

    A row of m float32 squares sums to about 1e-6 relative accuracy, ample for
    deciding when to stop; reported model errors use the exact float64
    :func:`linbtf.linalg.frobenius_norm2`.
    """
    if B.dtype != np.float32:
        from .metrics import frobenius_norm2

        return frobenius_norm2(B)
    step = max(1, (1 << 22) // max(1, B.shape[1]))
    return float(sum(np.einsum("ij,ij->i", B[r0 : r0 + step], B[r0 : r0 + step]).astype(np.float64).sum()
                     for r0 in range(0, B.shape[0], step)))


# -- backends (all on n <= m) -----------------------------------------------------------------------

def _exact(B, k, info, **_):
    U, S, Vt = _svd_small(B)
    info.passes = 1
    return U[:, :k], S[:k], Vt[:k], S


def _gram_matrix(B: np.ndarray, info: SvdInfo) -> np.ndarray:
    """``B B^T`` in float64, one column block at a time (a single pass)."""
    n, m = B.shape
    G = np.zeros((n, n), dtype=np.float64)
    t0 = time.perf_counter()
    for cols in column_blocks(n, m):
        blk = np.asarray(B[:, cols], dtype=np.float64)
        # numpy recognises blk @ blk.T and calls its own BLAS' syrk. Not scipy.linalg.blas.dsyrk:
        # the OpenBLAS bundled with scipy 1.17 segfaulted in it here for n = 16,384.
        G += blk @ blk.T
    info.gemm_seconds += time.perf_counter() - t0
    info.gemm_flops += float(n) * n * m
    info.passes += 1
    return G


#: Largest short side the Gram backend accepts. At n = 16,384 the process died with SIGSEGV
#: inside the bundled OpenBLAS/LAPACK (twice, in the Gram product and eigensolver path of
#: benchmarks/svd.py), so larger Gram problems are refused with an error instead.
GRAM_MAX_N = 12288


def _gram(B, k, info, **_):
    n, m = B.shape
    if n > GRAM_MAX_N:
        raise ShapeError(
            f"method='gram' needs an {n} x {n} Gram matrix; above {GRAM_MAX_N} the bundled LAPACK has "
            "crashed on this machine: use method='randomized' (or 'auto')"
        )
    G = _gram_matrix(B, info)
    _, U = scipy.linalg.eigh(G, lower=False, subset_by_index=(n - k, n - 1), check_finite=False,
                             overwrite_a=True, driver="evr")
    U = np.ascontiguousarray(U[:, ::-1], dtype=B.dtype)
    # X = U^T B and its small SVD (the paper's re-factorisation): orthonormal V without
    # dividing by S, which would amplify float32 round-off by sigma_1 / sigma_i.
    X = _Passes(B, info).left(U).T
    Ux, S, Vt = _svd_small(X)
    return U @ Ux, S, Vt, None


def _rank_k_error(s: np.ndarray, k: int, norm2: float) -> float:
    captured = float(np.sum(np.asarray(s[:k], dtype=np.float64) ** 2))
    return float(np.sqrt(max(norm2 - captured, 0.0) / norm2)) if norm2 > 0 else 0.0


def _randomized(B, k, info, *, oversample=None, power_iters="auto", rng=None, norm2=None, **_):
    n, m = B.shape
    l = min(n, k + (_default_oversample(k) if oversample is None else int(oversample)))
    passes = _Passes(B, info)
    gen = _as_rng(rng)
    auto = power_iters == "auto"
    q_max = MAX_POWER_ITERS if auto else int(power_iters)
    if auto and norm2 is None:
        norm2 = _norm2(B)
    omega = gen.standard_normal((m, l), dtype=np.float32).astype(B.dtype, copy=False)
    Q = _qr(passes.right(omega))
    del omega
    it = 0
    while True:
        # Z = B^T Q = P M: the singular values of M are those of Q^T B = Z^T, the current
        # rank-l model, whose rank-k error decides whether to iterate again.
        Z = passes.left(Q)  # (m, l), Fortran-ordered: the transpose of Q^T B
        orth = _gram_orth(Z)
        if orth is None:  # rank-deficient data: Householder is robust where the Gram matrix is not
            P, M = _qr_r(Z)
            S = np.linalg.svd(M, compute_uv=False)
        else:
            P, M, S = orth  # P is Z's memory
        del Z, orth
        err = _rank_k_error(S, k, norm2) if norm2 is not None else float("nan")
        info.history.append(err)
        info.error_estimate = err
        done = it >= q_max or (auto and _converged(info.history))
        if done:
            break
        Q = _qr(passes.right(P))
        del P  # the next Z replaces it
        it += 1
    info.power_iters = it
    # Make P orthonormal to float32 rounding (a second Gram step: P = P2 M2, cond(P) ~ 1),
    # then the small SVD of Q^T B = (P2 M2 M)^T = (M2 M)^T P2^T.
    second = _gram_orth(P)
    if second is None:
        P2, M2 = _qr_r(P)
    else:
        P2, M2, _ = second
    del P, second
    Wm, S, Vmt = _svd_small((M2 @ M).T)
    U = Q @ Wm[:, :k].astype(B.dtype)
    Vt = Vmt[:k].astype(B.dtype) @ P2.T  # (k, m), C-ordered as returned: no transposed copy
    return U, S[:k], Vt, None


def _converged(history: list) -> bool:
    """Whether the predicted remaining decrease of the error is below AUTO_POWER_RTOL of it."""
    if len(history) < 2:
        return False
    d = history[-2] - history[-1]
    if d <= 0:
        return True  # no progress at all: the subspace has converged to rounding
    if len(history) >= 3 and history[-3] > history[-2]:
        # The first decreases are often far steeper than the asymptotic rate: floor rho.
        rho = min(max(d / (history[-3] - history[-2]), 0.2), 0.95)
    else:
        rho = 0.5
    return d * rho / (1 - rho) <= AUTO_POWER_RTOL * history[-1]


def _default_oversample(k: int) -> int:
    # More oversampling lets fewer power iterations reach the same error; a GEMM of width
    # k + p costs only p / k more, so grow p with k.
    return max(20, k // 5)


def _randomized_tol(B, k_max, info, *, tol, block=None, power_iters=1, rng=None, norm2=None, **_):
    """Blocked adaptive range finder (randQB_EI): grow Q until ||B - Q Q^T B|| <= tol ||B||."""
    n, m = B.shape
    gen = _as_rng(rng)
    norm2 = _norm2(B) if norm2 is None else norm2
    b = block or max(16, min(128, k_max // 4 or 16))
    passes = _Passes(B, info)
    q = 1 if power_iters == "auto" else int(power_iters)
    Qs, Bs = np.zeros((n, 0), B.dtype), np.zeros((0, m), B.dtype)
    energy = norm2
    target = tol**2 * norm2
    while energy > target and Qs.shape[1] < k_max:
        bi = min(b, k_max - Qs.shape[1])
        omega = gen.standard_normal((m, bi), dtype=np.float32).astype(B.dtype, copy=False)
        Y = passes.right(omega) - Qs @ (Bs @ omega)
        for _ in range(q):
            Z = _qr(passes.left(_qr(Y)) - Bs.T @ (Qs.T @ Y))
            Y = passes.right(Z) - Qs @ (Bs @ Z)
        Qi = _qr(Y)
        Qi = _qr(Qi - Qs @ (Qs.T @ Qi))  # re-orthogonalise against the basis so far
        Bi = passes.left(Qi).T
        Qs, Bs = np.hstack([Qs, Qi]), np.vstack([Bs, Bi])
        energy -= float(np.sum(np.asarray(Bi, np.float64) ** 2))
        info.history.append(float(np.sqrt(max(energy, 0) / norm2)))
    Ub, S, Vt = _svd_small(Bs)
    # Smallest rank of the computed factorisation whose estimated error meets tol.
    tail = norm2 - np.cumsum(np.asarray(S, np.float64) ** 2)
    ok = np.flatnonzero(tail <= target)
    k = int(ok[0]) + 1 if ok.size else S.size
    info.error_estimate = float(np.sqrt(max(tail[k - 1], 0) / norm2))
    info.power_iters = q
    return Qs @ Ub[:, :k], S[:k], np.ascontiguousarray(Vt[:k]), None


def _empca(B, k, info, *, mask=None, max_iter=None, rtol=1e-6, rng=None, **_):
    """Roweis EM-PCA; with a mask, missing entries are re-imputed from the model each iteration.

    With the loadings C kept orthonormal, the E-step ``X = (C^T C)^-1 C^T B`` is
    ``C^T B``, and the M-step ``C = B X^T (X X^T)^-1`` spans the same space as
    ``B X^T``, so one iteration is ``C <- orth(B (C^T B)^T)``: two passes.
    """
    n, m = B.shape
    gen = _as_rng(rng)
    max_iter = max_iter or (500 if mask is not None else 100)
    filled = B.copy() if mask is not None else B  # missing entries start at 0 (zeroed by the caller)
    passes = _Passes(filled, info)
    norm2 = _norm2(filled)
    C = _qr(gen.standard_normal((n, k)).astype(B.dtype))
    prev = np.inf
    it = 0
    while True:
        X = passes.left(C).T  # E-step
        if mask is not None:
            model = C @ X
            err = float(np.sqrt(np.sum(np.where(mask, B - model, 0).astype(np.float64) ** 2) / norm2))
            np.copyto(filled, model, where=~mask)  # impute what was not measured
        else:
            # C orthonormal: ||B - C C^T B||^2 = ||B||^2 - ||X||^2.
            err = float(np.sqrt(max(norm2 - float(np.sum(np.asarray(X, np.float64) ** 2)), 0.0) / norm2))
        info.history.append(err)
        if abs(prev - err) <= rtol * max(err, 1e-30) or it >= max_iter:
            break
        prev = err
        C = _qr(passes.right(np.ascontiguousarray(X.T)))  # M-step
        it += 1
    info.power_iters = it
    info.error_estimate = err
    Ux, S, Vt = _svd_small(passes.left(C).T)
    return C @ Ux, S, np.ascontiguousarray(Vt), None


_BACKENDS = {"exact": _exact, "gram": _gram, "randomized": _randomized, "empca": _empca}


# -- planning ---------------------------------------------------------------------------------------

def plan(shape, k: int, *, dtype=np.float32, memory: int | None = None) -> tuple[str, str]:
    """The backend ``method="auto"`` uses for a matrix of ``shape`` and rank ``k``, and why.

    Costs are counted in flops: the exact SVD of an r x M matrix (r = min side)
    ~ 4 r^2 M + 8 r^3; the Gram method ~ r^2 M in float64 (counted twice, the
    rate of float32) + 2 r^3 for the eigensolver plus a pass; the randomized
    method ~ 2 r M l per pass for an expected 6 passes (q = 2), l = k + p.

    Parameters
    ----------
    shape : (int, int)
    k : int
    dtype : numpy dtype
    memory : int, optional
        Bytes the method may allocate beyond the input (default: no limit);
        rules out the Gram method when its r x r float64 matrix does not fit.

    Returns
    -------
    method, reason : str
    """
    r, M = sorted(int(s) for s in shape)
    l = min(r, k + _default_oversample(k))
    cost_exact = 4.0 * r * r * M + 8.0 * r**3
    cost_gram = 2.0 * r * r * M + 2.0 * r**3 + 2.0 * r * M * k
    cost_rand = 6 * 2.0 * r * M * l + 4.0 * M * l * l * 3
    if np.dtype(dtype) == np.float64:
        cost_gram /= 2  # float64 data: the Gram pass runs at the data's own rate
    if (memory is not None and 8 * r * r > memory) or r > GRAM_MAX_N:
        cost_gram = np.inf
    if l >= r or cost_exact <= min(cost_gram, cost_rand):
        return "exact", f"k + p = {l} close to min(n, m) = {r}, or small: the exact SVD is cheapest"
    if cost_gram <= cost_rand:
        return "gram", f"the {r} x {r} Gram matrix costs less than ~6 randomized passes of width {l}"
    return "randomized", f"~6 passes of width {l} over {r} x {M} cost less than the Gram or exact SVD"


# -- entry point ------------------------------------------------------------------------------------

def truncated_svd(B, k: int | None = None, method: str = "auto", *, tol: float | None = None,
                  oversample: int | None = None, power_iters: int | str = "auto", mask=None,
                  max_iter: int | None = None, rng=None, memory: int | None = None,
                  return_spectrum: bool = False, return_info: bool = False):
    """Leading singular triplets of ``B``.

    Parameters
    ----------
    B : array_like, shape (n, m)
        float32 stays float32 (accumulations that need it run in float64);
        other real types are computed in float64.
    k : int, optional
        Rank, ``1 <= k <= min(n, m)``. With ``tol`` it is the largest rank
        allowed (default min(n, m)).
    method : {"auto", "exact", "gram", "randomized", "empca"}
        See the module notes; ``auto`` logs (logger ``linbtf.linalg``) and
        reports in ``info`` which one it picked.
    tol : float, optional
        Target relative Frobenius error: the rank grows until it is met
        (randomized blocked range finder; ``method`` must be ``auto`` or
        ``randomized``).
    oversample : int, optional
        Randomized: extra sketch columns p (default max(20, k // 5)).
    power_iters : int or "auto"
        Randomized: power iterations q; ``"auto"`` stops when one more would
        change the rank-k error by less than 0.1 %.
    mask : array_like of bool, shape (n, m), optional
        EM-PCA: True where ``B`` is observed. Unobserved entries may hold
        anything, NaN included.
    max_iter : int, optional
        EM-PCA iteration cap (default 100, 500 with a mask).
    rng : numpy.random.Generator or int, optional
        Seed of the random sketch (randomized) or start (EM-PCA); the result
        is deterministic for a given seed.
    memory : int, optional
        Bytes ``auto`` may plan for beyond the input.
    return_spectrum : bool
        Also return every singular value computed (``exact``: all min(n, m)).
    return_info : bool
        Also return an :class:`SvdInfo`.

    Returns
    -------
    U : ndarray, shape (n, k)
        Orthonormal columns.
    S : ndarray, shape (k,)
        Descending, non-negative.
    Vt : ndarray, shape (k, m)
        Orthonormal rows.
    spectrum : ndarray, optional
        With ``return_spectrum``.
    info : SvdInfo, optional
        With ``return_info``.

    Examples
    --------
    >>> import numpy as np
    >>> from linbtf.linalg import truncated_svd
    >>> B = np.random.default_rng(0).standard_normal((50, 400)).astype(np.float32)
    >>> U, S, Vt = truncated_svd(B, 5, method="randomized", rng=0)
    >>> U.shape, S.dtype
    ((50, 5), dtype('float32'))
    """
    t0 = time.perf_counter()
    B = np.asarray(B)
    if B.ndim != 2:
        raise ShapeError(f"truncated_svd needs a matrix, got shape {B.shape}")
    if B.dtype != np.float32:
        B = B.astype(np.float64)
    if method not in METHODS:
        raise ValueError(f"unknown SVD method {method!r}; available: {METHODS}")
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != B.shape:
            raise ShapeError(f"mask shape {mask.shape} differs from the matrix shape {B.shape}")
        if method not in ("auto", "empca"):
            raise ValueError(f"missing entries need method='empca', not {method!r}")
        method = "empca"
        if not mask.any():
            raise ShapeError("the mask observes no entry")
        if not np.all(np.isfinite(B[mask])):
            raise ShapeError("truncated_svd: observed entries hold NaN or Inf")
        B = np.where(mask, B, 0).astype(B.dtype)
    elif not np.isfinite(B.sum(dtype=np.float64)):
        # One float64 sum (which cannot overflow for finite float32 data) instead of a
        # full boolean temporary; NaN and Inf propagate into it.
        raise ShapeError("truncated_svd: the matrix holds NaN or Inf")
    r = min(B.shape)
    if tol is not None:
        if not 0 < tol < 1:
            raise ValueError(f"tol must be in (0, 1), got {tol}")
        if method not in ("auto", "randomized"):
            raise ValueError(f"tol= needs method 'randomized' (or 'auto'), not {method!r}")
        k = r if k is None else k
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 1 <= k <= r:
        raise ShapeError(f"rank k must be an integer in [1, {r}] for a {B.shape} matrix, got {k!r}")
    k = int(k)
    if power_iters != "auto" and (not isinstance(power_iters, (int, np.integer)) or power_iters < 0):
        raise ValueError(f"power_iters must be a non-negative integer or 'auto', got {power_iters!r}")

    reason = ""
    if tol is not None:
        method, reason = "randomized", "tol= given: adaptive blocked range finder"
    elif method == "auto":
        method, reason = plan(B.shape, k, dtype=B.dtype, memory=memory)
        log.info("truncated_svd auto: %s (%s)", method, reason)
    # The iterative backends see n <= m; LAPACK is given B as it is (its divide and conquer is
    # more than twice as fast on a tall C-ordered matrix as on the Fortran-ordered transpose).
    transposed = B.shape[0] > B.shape[1] and method != "exact"
    Bw = B.T if transposed else B
    Mw = mask.T if (transposed and mask is not None) else mask
    info = SvdInfo(method=method, reason=reason)
    opts = dict(oversample=oversample, power_iters=power_iters, rng=rng, mask=Mw, max_iter=max_iter)
    if tol is not None:
        U, S, Vt, spectrum = _randomized_tol(Bw, k, info, tol=tol, **opts)
    else:
        U, S, Vt, spectrum = _BACKENDS[method](Bw, k, info, **opts)
    if transposed:
        U, Vt = Vt.T, U.T
    dtype = B.dtype
    U, S, Vt = (np.ascontiguousarray(a, dtype=dtype) for a in (U, S, Vt))
    info.rank = S.shape[0]
    info.seconds = time.perf_counter() - t0
    out = [U, S, Vt]
    if return_spectrum:
        out.append(spectrum if spectrum is not None else S.copy())
    if return_info:
        out.append(info)
    return tuple(out)
