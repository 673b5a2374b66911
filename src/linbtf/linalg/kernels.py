"""Dense kernels of the SVD engine, each written once.

The algorithms of :mod:`linbtf.linalg.algorithms` call these on the small and
"row side" arrays they hold in memory; the data providers of
:mod:`linbtf.linalg.passes` call them on their blocks. Organised after
scikit-learn's ``utils/extmath.py``.

Notation: the matrix seen by an algorithm is A (r x M, r <= M), a sketch has
l = k + p columns; the "long side" has M rows, the "short side" r.

References
----------
.. [1] Halko, Martinsson, Tropp, "Finding structure with randomness:
   probabilistic algorithms for constructing approximate matrix
   decompositions", SIAM Review 53(2), 2011.
.. [2] Fukaya, Kannan, Nakatsukasa, Yamamoto, Yanagisawa, "Shifted Cholesky
   QR for computing the QR factorization of ill-conditioned matrices", SIAM
   J. Sci. Comput. 42(1), 2020 (Gram-based orthonormalisation and its limit).
.. [3] Demmel, Grigori, Hoemmen, Langou, "Communication-optimal parallel and
   sequential QR and LU factorizations", SIAM J. Sci. Comput. 34(1), 2012
   (TSQR, the Householder fallback over blocks).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator

import numpy as np
import scipy.linalg

from ..errors import ArgumentError, RankError, ShapeError

__all__ = [
    "check_rank",
    "check_power_iters",
    "cross_gram64",
    "default_oversample",
    "sketch_width",
    "one_pass_width",
    "svd_flip",
    "orthonormalize",
    "gram_orthonormalizer",
    "gram64",
    "gram_rows",
    "add_gram",
    "small_svd",
    "top_eigh",
    "rank_k_error",
    "converged",
    "sketch_rows",
    "fast_norm2",
    "AUTO_POWER_RTOL",
    "MAX_POWER_ITERS",
    "SKETCH_ROWS",
    "RANK_DEFICIENT_RTOL",
    "GRAM_BLOCK_ENTRIES",
    "BLOCK_ENTRIES",
    "UPDATE_COLUMNS",
    "column_blocks",
    "frobenius_norm2",
    "sum_of_squares",
]

#: Automatic power iterations stop when the predicted remaining decrease of the rank-k error is
#: below this fraction of it (0.6 %). Convergence is geometric: with ratio rho between the last two
#: decreases d, what is left is about d rho / (1 - rho).
AUTO_POWER_RTOL = 6e-3
#: Most power iterations ``power_iters="auto"`` runs.
MAX_POWER_ITERS = 12
#: The Gram-based orthonormalisation gives up (and Householder takes over) when the smallest
#: eigenvalue of the Gram matrix is below this fraction of the largest: the columns are then
#: numerically dependent in float64 (cond > ~3e6).
RANK_DEFICIENT_RTOL = 1e-13
#: Rows of the Gaussian sketch drawn from one seed: the sketch is a fixed function of the seed on
#: this grid, whatever blocks a provider reads, so every provider draws the same numbers.
SKETCH_ROWS = 4096
#: Entries of one float64 block in a Gram accumulation. Wide blocks matter: OpenBLAS' dsyrk
#: (numpy's ``X @ X.T`` and scipy's ``blas.dsyrk`` alike) segfaults for an n x w operand with
#: n = 16,384 and w = 1,024 (see BENCHMARKS.md, "The Gram path"); :func:`add_gram` uses GEMM on
#: row panels instead, which has no such limit.
GRAM_BLOCK_ENTRIES = 1 << 24
#: Entries of one column block in :func:`column_blocks` (float64 temporaries of ~128 MiB).
BLOCK_ENTRIES = 1 << 24
#: Columns per update of the one-pass method (:func:`linbtf.linalg.algorithms.one_pass_svd`): a fixed
#: grid, so that every provider's blocks (multiples of it) give the same factors.
UPDATE_COLUMNS = 256


# -- column blocking -----------------------------------------------------------------------------


def column_blocks(n_rows: int, n_cols: int, *, entries: int | None = None) -> Iterator[slice]:
    """Walk a short, wide (n_rows, n_cols) matrix a slab of columns at a time, in bounded memory.

    Parameters
    ----------
    n_rows, n_cols : int
        Shape of the matrix.
    entries : int, optional
        About how many entries each block holds (default :data:`BLOCK_ENTRIES`,
        read at each call); every block has at least one column.

    Yields
    ------
    slice
        Consecutive column ranges covering ``0:n_cols``, each of
        ``max(1, entries // n_rows)`` columns (the last one shorter).
    """
    entries = BLOCK_ENTRIES if entries is None else entries
    step = max(1, entries // max(1, n_rows))
    for j0 in range(0, n_cols, step):
        yield slice(j0, min(n_cols, j0 + step))


# -- argument rules ------------------------------------------------------------------------------


def check_rank(k, shape, *, name: str = "k") -> int:
    """The one rank rule of linbtf: an integer k in [1, min(n, m)].

    Parameters
    ----------
    k : int
    shape : (int, int)
        Shape (n, m) of the matrix.
    name : str
        The argument's name in the message (``k``, ``rank``, ``--rank``).

    Returns
    -------
    int

    Raises
    ------
    RankError
        Naming the argument, the range and the matrix' shape.
    """
    n, m = (int(s) for s in shape)
    r = min(n, m)
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or not 1 <= k <= r:
        raise RankError(f"{name} must be an integer in [1, {r}] = [1, min(n, m)] for a {n} x {m} matrix, got {k!r}")
    return int(k)


def check_power_iters(power_iters) -> int | float | str:
    """``"auto"`` or a non-negative multiple of 1/2 (an int where whole); an :class:`ArgumentError` otherwise.

    A half iteration is one more pass: q power iterations make 2q + 2
    passes (:func:`linbtf.linalg.algorithms.range_finder`).
    """
    if isinstance(power_iters, str) and power_iters == "auto":
        return "auto"
    ok = not isinstance(power_iters, (bool, np.bool_)) and isinstance(
        power_iters, (int, float, np.integer, np.floating)
    )
    if not ok or not np.isfinite(power_iters) or power_iters < 0 or (2 * power_iters) % 1:
        raise ArgumentError(
            f"power_iters must be 'auto' or a multiple of 0.5 >= 0 (q iterations make "
            f"2q + 2 passes), got {power_iters!r}"
        )
    return int(power_iters) if float(power_iters).is_integer() else float(power_iters)


def default_oversample(k: int) -> int:
    """Default oversampling p = max(20, k // 5).

    More oversampling lets fewer power iterations reach the same error; a GEMM
    of width k + p costs only p / k more, so p grows with k.
    """
    return max(20, k // 5)


def sketch_width(k: int, r: int, *, oversample: int | None = None) -> int:
    """l = min(r, k + p): the width of a rank-k sketch of a matrix of short side r."""
    if oversample is None:
        p = default_oversample(k)
    elif isinstance(oversample, (bool, np.bool_)) or not isinstance(oversample, (int, np.integer)) or oversample < 0:
        raise ArgumentError(f"oversample must be an integer >= 0, got {oversample!r}")
    else:
        p = int(oversample)
    return min(int(r), int(k) + p)


def one_pass_width(k: int, r: int, *, oversample: int | None = None) -> int:
    """l = min(r, k + p) of the one-pass method, p = max(20, k // 2) by default.

    The one-pass method (:func:`linbtf.linalg.algorithms.one_pass_svd`) keeps
    a rank-l model of the columns seen so far; components beyond l are
    dropped block by block, so it oversamples more than the methods that can
    read the data again (measured on the benchmark matrices, docs/guide/one-pass.md:
    l = 1.5 k gives 1.00x to 1.01x the optimum at k = 32 to 128).
    """
    if oversample is None:
        return min(int(r), int(k) + max(20, int(k) // 2))
    return sketch_width(k, r, oversample=oversample)


# -- signs ---------------------------------------------------------------------------------------


def svd_flip(U: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic signs: the entry of largest magnitude in each column of U is positive.

    Singular vectors are defined up to a common sign per pair (u_i, v_i);
    this fixes it, as scikit-learn's ``svd_flip(u_based_decision=True)``
    does, so that every provider and every backend returns the same factors.
    Ties (equal magnitudes) go to the first such entry.

    Parameters
    ----------
    U : ndarray, shape (n, k)
    V : ndarray, shape (m, k)
        The right factor as columns (linbtf's one orientation).

    Returns
    -------
    U, V : ndarray
        Flipped in place where writable, and returned.
    """
    if U.shape[1] == 0:
        return U, V
    rows = np.argmax(np.abs(U), axis=0)
    signs = np.sign(U[rows, np.arange(U.shape[1])])
    signs[signs == 0] = 1
    signs = signs.astype(U.dtype)
    U *= signs
    V *= signs.astype(V.dtype)
    return U, V


# -- orthonormalisation --------------------------------------------------------------------------


def gram64(A: np.ndarray) -> np.ndarray:
    """``A^T A`` in float64 for a tall A, over row blocks (bounded temporaries).

    Parameters
    ----------
    A : ndarray, shape (M, l)

    Returns
    -------
    ndarray, shape (l, l), float64
    """
    return gram_rows(A.T)


def cross_gram64(Zs, Z: np.ndarray) -> np.ndarray:
    """``[Z_0, Z_1, ...]^T Z`` in float64 for tall blocks Z_i (M, b_i) and Z (M, b), over row panels.

    Parameters
    ----------
    Zs : sequence of ndarray, shapes (M, b_i)
    Z : ndarray, shape (M, b)

    Returns
    -------
    ndarray, shape (sum b_i, b), float64
    """
    widths = [z.shape[1] for z in Zs]
    out = np.zeros((sum(widths), Z.shape[1]), dtype=np.float64)
    step = max(1, (GRAM_BLOCK_ENTRIES // 4) // max(1, Z.shape[1] + max(widths, default=0)))
    for r0 in range(0, Z.shape[0], step):
        Zr = np.asarray(Z[r0 : r0 + step], dtype=np.float64)
        a = 0
        for zi, wi in zip(Zs, widths):
            out[a : a + wi] += np.asarray(zi[r0 : r0 + step], dtype=np.float64).T @ Zr
            a += wi
    return out


def add_gram(G: np.ndarray, block: np.ndarray) -> None:
    """``G += X X^T`` in float64 for a block X (r x w) of columns: the Gram block sum.

    Computed as GEMMs of row panels against the whole block rather than one
    SYRK: OpenBLAS' dsyrk crashes for r >= 16,384 with wide blocks (see
    :data:`GRAM_BLOCK_ENTRIES`); GEMM does twice the flops of SYRK on the
    diagonal panels only, about 1/panels more in all.

    Parameters
    ----------
    G : ndarray, shape (r, r), float64
        Updated in place.
    block : ndarray, shape (r, w)
    """
    r = block.shape[0]
    X = np.asarray(block, dtype=np.float64)
    panel = 4096
    for a in range(0, r, panel):
        G[a : a + panel] += X[a : a + panel] @ X.T


def gram_rows(B: np.ndarray) -> np.ndarray:
    """``B B^T`` in float64, summed over column blocks (float64 temporaries of 32 MiB at most).

    Parameters
    ----------
    B : ndarray, shape (n, m)

    Returns
    -------
    ndarray, shape (n, n), float64
    """
    n, m = B.shape
    G = np.zeros((n, n), dtype=np.float64)
    step = max(1, (GRAM_BLOCK_ENTRIES // 4) // max(1, n))
    for j0 in range(0, m, step):
        add_gram(G, B[:, j0 : j0 + step])
    return G


def gram_orthonormalizer(G: np.ndarray, *, rtol: float = RANK_DEFICIENT_RTOL):
    """From G = Z^T Z (float64): C with P = Z C orthonormal, M with Z = P M, and Z's singular values.

    ``G = W diag(w) W^T`` gives ``C = W diag(w)^-1/2`` and
    ``M = diag(w)^1/2 W^T``; the singular values of Z are ``sqrt(w)``, exact
    to float64 rounding of G. P is orthonormal up to eps cond(Z) of Z's dtype
    (applying the rule once more to P makes it orthonormal to rounding).

    Parameters
    ----------
    G : ndarray, shape (l, l), float64
    rtol : float
        Z counts as rank deficient when ``w_min <= rtol w_max``.

    Returns
    -------
    (C, M, s) : ndarrays (l, l), (l, l), (l,), float64, or None
        None when Z is numerically rank deficient: the caller falls back to
        Householder (:func:`orthonormalize` or a provider's ``qr``).
    """
    w, W = top_eigh(G, G.shape[0])
    if w.size == 0 or w[-1] <= rtol * w[0]:
        return None
    sw = np.sqrt(w)
    return W / sw, sw[:, None] * W.T, sw


def orthonormalize(A: np.ndarray, *, method: str = "householder", overwrite: bool = False):
    """An orthonormal basis Q of span(A) and R with A = Q R (R float64, l x l).

    Parameters
    ----------
    A : ndarray, shape (M, l), M >= l
    method : {"householder", "gram"}
        ``householder``: LAPACK's geqrf/orgqr, R upper triangular, robust for
        any A. ``gram``: from the float64 Gram matrix (:func:`gram_orthonormalizer`),
        two GEMM-shaped products, several times faster than Householder for
        a 65,536 x 600 A; R is then not triangular, and Q is orthonormal to
        eps cond(A) (call it again on Q for orthonormality to rounding).
        Where A is numerically rank deficient the Gram variant falls back to
        Householder (the rank-deficient fallback).
    overwrite : bool
        Let Q use A's memory (``gram``: Q is A, overwritten row block by row
        block; no second M x l array).

    Returns
    -------
    Q : ndarray, shape (M, l), A's dtype
    R : ndarray, shape (l, l), float64
    """
    if method == "gram":
        orth = gram_orthonormalizer(gram64(A))
        if orth is not None:
            C, R, _ = orth
            Q = A if overwrite else A.copy()
            Cd = C.astype(A.dtype)
            step = max(1, (1 << 22) // max(1, A.shape[1]))
            for r0 in range(0, A.shape[0], step):
                Q[r0 : r0 + step] = Q[r0 : r0 + step] @ Cd
            return Q, R
    elif method != "householder":
        raise ArgumentError(f"orthonormalize method must be 'householder' or 'gram', got {method!r}")
    Q, R = scipy.linalg.qr(A, mode="economic", overwrite_a=overwrite, check_finite=False)
    return Q, R.astype(np.float64)


# -- small dense factorizations ------------------------------------------------------------------

#: Factorisations of matrices up to this side run LAPACK on one thread. Two BLAS pools share the
#: process (numpy's and scipy's OpenBLAS, torch's OpenMP beside them), and the one that just ran a
#: pass keeps its threads spinning: scipy's two-thread eigh of a 614 x 614 Gram matrix then took
#: 6.6 s against 0.17 s on one thread, 0.33 s against 0.002 s at 153 (issue 16, a loaded 2-core
#: machine); on one thread these sizes lose little even when the cores are free.
ONE_THREAD_SIDE = 2048
_POOLS = None


def cores() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


_BLAS_POOL = None
#: The prefix of the :func:`blas_pool` threads' names (a task there runs its parts in its own thread).
BLAS_POOL_PREFIX = "linbtf-blas"


def blas_pool():
    """The process' pool of one Python thread per core, for products split into parts that each run on
    one BLAS thread (numpy releases the GIL in the BLAS): made on first use."""
    global _BLAS_POOL
    if _BLAS_POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _BLAS_POOL = ThreadPoolExecutor(max_workers=cores(), thread_name_prefix=BLAS_POOL_PREFIX)
    return _BLAS_POOL


def run_parts(fn, items: list, *, at_once: bool = True) -> list:
    """``[fn(x) for x in items]`` with the BLAS on one thread: each call on a :func:`blas_pool` thread
    (at once on the cores) where ``at_once``, else one after another here. Within a pool thread, whose
    pool is busy with it, the calls always run in turn. The parts are the parallelism: each one's result
    is the same whichever way they ran."""
    with one_thread():
        if not at_once or len(items) < 2 or threading.current_thread().name.startswith(BLAS_POOL_PREFIX):
            return [fn(x) for x in items]
        return list(blas_pool().map(fn, items))


def one_thread(side: int = 0):
    """A context running the BLAS on one thread when ``side <= ONE_THREAD_SIDE`` (else a no-op).

    ``side`` is the largest dimension of the small product or factorisation inside; the default 0
    always limits (the few-MFLOP products of an out-of-core block step: waking the worker threads for
    them costs more than it saves when the cores are busy -- the float64 Gram of each B_j^T Q,
    2,304 x 84, took 84 ms threaded and under 2 ms on one thread on the 2-core machine at load 10).
    """
    global _POOLS
    if side > ONE_THREAD_SIDE:
        return contextlib.nullcontext()
    if _POOLS is None:
        from threadpoolctl import ThreadpoolController

        _POOLS = ThreadpoolController()  # found once: scanning the loaded libraries costs milliseconds
    return _POOLS.limit(limits=1, user_api="blas")


def small_svd(A: np.ndarray):
    """Thin SVD ``A = W diag(s) Vt`` of an in-memory matrix: gesdd, gesvd where it fails to converge.

    Returns
    -------
    W : ndarray, shape (p, min(p, q))
    s : ndarray, shape (min(p, q),)
    Vt : ndarray, shape (min(p, q), q)
    """
    with one_thread(max(A.shape)):
        try:
            return scipy.linalg.svd(A, full_matrices=False, lapack_driver="gesdd", check_finite=False)
        except np.linalg.LinAlgError:
            # gesdd's divide and conquer occasionally fails to converge; gesvd is slower but robust.
            return scipy.linalg.svd(A, full_matrices=False, lapack_driver="gesvd", check_finite=False)


def top_eigh(G: np.ndarray, k: int, *, overwrite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The k leading eigenpairs of a symmetric G, descending: the one eigensolver of linbtf.

    LAPACK's dsyevr (MRRR) by index, ``subset_by_index=(n - k, n - 1)``, where
    k is at most n / 8; above that all of them with dsyevd (divide and
    conquer), and the leading k kept. Measured on one thread (how sides up to
    :data:`ONE_THREAD_SIDE` run) on the 2-core machine, graded and Gaussian
    spectra, n = 320 to 2,048: dsyevr by index takes 0.4-0.6x dsyevd's time at
    k = n / 20, 0.5-0.9x at n / 10, 0.7-1.6x at n / 4 and 1.0-2.5x at 0.43 n
    (the one-pass update's l of l + 256 at l = 192: 2.0-2.4x; benchmarks/micro.py eigh).
    Negative eigenvalues of a Gram matrix (float64 rounding) are clipped to 0.

    Parameters
    ----------
    G : ndarray, shape (n, n)
        Upper triangle used.
    k : int
        1 <= k <= n.
    overwrite : bool
        Let LAPACK destroy G (saves an n x n copy).

    Returns
    -------
    w : ndarray, shape (k,)
        Eigenvalues, descending, >= 0.
    W : ndarray, shape (n, k)
        Orthonormal eigenvectors, C-ordered.
    """
    n = G.shape[0]
    k = check_rank(k, G.shape)
    with one_thread(n):
        if 8 * k > n:
            w, W = scipy.linalg.eigh(G, lower=False, check_finite=False, overwrite_a=overwrite, driver="evd")
            w, W = w[n - k :], W[:, n - k :]
        else:
            w, W = scipy.linalg.eigh(
                G, lower=False, check_finite=False, overwrite_a=overwrite, driver="evr", subset_by_index=(n - k, n - 1)
            )
    return w[::-1].clip(min=0), np.ascontiguousarray(W[:, ::-1])


# -- errors and stopping rules -------------------------------------------------------------------


def rank_k_error(s: np.ndarray, k: int, norm2: float) -> float:
    """Relative error ``sqrt(max(||A||^2 - sum_{i<k} s_i^2, 0) / ||A||^2)`` of a rank-k model."""
    captured = float(np.sum(np.asarray(s[:k], dtype=np.float64) ** 2))
    return float(np.sqrt(max(norm2 - captured, 0.0) / norm2)) if norm2 > 0 else 0.0


def converged(history: list) -> bool:
    """Whether the predicted remaining decrease of the error is below :data:`AUTO_POWER_RTOL` of it.

    Parameters
    ----------
    history : list of float
        Rank-k error estimates after each power iteration.
    """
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


def sum_of_squares(a: np.ndarray) -> float:
    """Sum of squares of a contiguous float64 block (BLAS dot, far faster than einsum)."""
    a = np.ascontiguousarray(a).ravel()
    return float(a @ a)


def frobenius_norm2(B) -> float:
    """Squared Frobenius norm in float64, over contiguous row blocks (one read of B)."""
    B = np.asarray(B)
    if B.ndim != 2:
        raise ShapeError(f"frobenius_norm2 needs a matrix, got shape {B.shape}")
    step = max(1, BLOCK_ENTRIES // max(1, B.shape[1]))
    total = 0.0
    for r0 in range(0, B.shape[0], step):
        total += sum_of_squares(np.asarray(B[r0 : r0 + step], dtype=np.float64))
    return float(total)


def fast_norm2(B: np.ndarray) -> float:
    """``||B||^2`` for stopping rules: float32 row sums (memory speed), added up in float64.

    A row of m float32 squares sums to about 1e-6 relative accuracy, ample for
    deciding when to stop; reported model errors use the exact float64
    :func:`linbtf.linalg.frobenius_norm2`.
    """
    if B.dtype != np.float32:
        return frobenius_norm2(B)
    if B.flags.f_contiguous and not B.flags.c_contiguous:
        B = B.T  # the same norm; row sums of an F-ordered array would stride across its columns (2x slower)
    step = max(1, (1 << 22) // max(1, B.shape[1]))
    return float(
        sum(
            np.einsum("ij,ij->i", B[r0 : r0 + step], B[r0 : r0 + step]).astype(np.float64).sum()
            for r0 in range(0, B.shape[0], step)
        )
    )


# -- the sketch ----------------------------------------------------------------------------------


def sketch_rows(seed: int, a: int, b: int, l: int, *, dtype=np.float32) -> np.ndarray:
    """Rows a:b of the (M x l) Gaussian sketch of ``seed``: a fixed function of (seed, row).

    Row i comes from the generator seeded ``[seed, i // SKETCH_ROWS]``, so
    any provider reading any blocks (and a resumed run) draws the same
    numbers as one that draws the whole sketch at once.
    """
    out = np.empty((b - a, l), dtype=dtype)
    c = a // SKETCH_ROWS
    while c * SKETCH_ROWS < b:
        c0, c1 = c * SKETCH_ROWS, (c + 1) * SKETCH_ROWS
        lo, hi = max(a, c0), min(b, c1)
        chunk = np.random.default_rng([seed, c]).standard_normal((min(c1, hi) - c0, l), dtype=np.float32)
        out[lo - a : hi - a] = chunk[lo - c0 : hi - c0]
        c += 1
    return out
