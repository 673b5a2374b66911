"""Truncated SVD of an in-memory matrix, and the dispatch of the engine's methods.

:func:`truncated_svd` checks its arguments once, wraps the matrix in the
in-memory provider (:class:`~linbtf.linalg.passes.ArrayPasses`) and runs one
of the algorithms of :mod:`linbtf.linalg.algorithms` through
:func:`run_method`, the same function the out-of-core
(:mod:`linbtf.scale.outofcore`) and distributed
(:mod:`linbtf.scale.distributed`) entry points call with their providers.
Every result is ``(U, S, V)`` with V (m, k), the right factor as columns,
signs fixed by :func:`~linbtf.linalg.kernels.svd_flip`.

BTF matrices are short and wide (n = 6,561 to 26,136 angle pairs, m = 10^4 to
10^6 texels) and the wanted ranks are large (128 to 2,048); a pass over the
data costs one GEMM of (n x m) by (m x l), so the number of passes is the
measure of cost (docs/architecture.md section 2.1). Providers present a tall matrix as
its transpose, so the algorithms see r = min(n, m) rows.

``exact``
    LAPACK divide and conquer (gesdd) on the whole matrix: the reference
    (in memory only).
``gram``
    Eigenvectors of the float64 Gram matrix of the short side (B B^T, or
    B^T B for a tall B), then U^T B and its small SVD: two passes, exact for
    the leading components (:func:`~linbtf.linalg.algorithms.gram_svd`).
``randomized``
    Randomized range finder with power iterations and an automatic stop
    (:func:`~linbtf.linalg.algorithms.randomized_svd`); with ``tol=`` the
    rank grows block by block until the estimated relative error is met
    (:func:`~linbtf.linalg.algorithms.adaptive_randomized_svd`).
``krylov``
    Block Krylov space (block Lanczos, Musco and Musco 2015) with an
    automatic stop; the same error as ``randomized`` in about half the
    flops (:func:`~linbtf.linalg.algorithms.krylov_svd`; in memory, on the
    CPU).
``empca``
    Roweis' EM-PCA; with ``mask=`` missing entries are imputed
    (:func:`~linbtf.linalg.algorithms.empca`).
``one-pass``
    One read of the data: an incremental SVD over fixed groups of columns
    (:func:`~linbtf.linalg.algorithms.one_pass_svd`), for data bound by the
    read (out of core on a cold disk); its error is estimated without
    another pass.
``auto``
    Picks by shape, rank and memory (:func:`choose_method`).

References
----------
.. [1] Halko, Martinsson, Tropp, SIAM Review 53(2), 2011.
.. [2] Martinsson, Voronin, SIAM J. Sci. Comput. 38(5), 2016.
.. [3] Roweis, "EM algorithms for PCA and SPCA", NIPS 10, 1998.
.. [4] Eckart, Young, "The approximation of one matrix by another of lower
   rank", Psychometrika 1(3), 1936.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import ArgumentError, NonFiniteError, ShapeError
from ..rng import DEFAULT_SEED, seed_of
from . import algorithms
from .kernels import check_power_iters, check_rank, one_pass_width, sketch_width, small_svd, svd_flip
from .passes import MaskedArrayPasses

__all__ = ["truncated_svd", "choose_method", "run_method", "METHODS", "SvdInfo", "SvdResult"]

log = logging.getLogger("linbtf.linalg")

METHODS = ("auto", "exact", "gram", "randomized", "krylov", "empca", "one-pass")


@dataclass
class SvdInfo:
    """What a truncated SVD did: the method, its passes over the data and its timings.

    Attributes
    ----------
    method : str
        The method that ran (``auto`` resolved).
    reason : str
        Why ``auto`` chose it (empty otherwise).
    passes : int
        Full passes over the matrix (GEMMs with one dimension n x m).
    power_iters : int or float
        Power (or EM) iterations run; a half where the range finder stopped
        after a product with B (passes = 2 q + 2).
    rank : int
        Components returned.
    error_estimate : float
        The relative error of the returned rank-k model as the method
        estimated it (NaN where it has no estimate).
    gemm_seconds : float
        Time spent in the passes.
    gemm_flops : float
        Floating-point operations of those passes.
    seconds : float
        Total wall time.
    history : list of float
        The error estimate after each iteration.
    """

    method: str
    reason: str = ""
    passes: int = 0
    power_iters: int | float = 0
    rank: int = 0
    error_estimate: float = float("nan")
    gemm_seconds: float = 0.0
    gemm_flops: float = 0.0
    seconds: float = 0.0
    history: list = field(default_factory=list)

    @property
    def gemm_gflops(self) -> float:
        """Rate of the passes in GFLOP/s."""
        return self.gemm_flops / self.gemm_seconds / 1e9 if self.gemm_seconds > 0 else float("nan")


class _Factors(NamedTuple):
    U: np.ndarray
    S: np.ndarray
    V: np.ndarray


class SvdResult(_Factors):
    """``(U, S, V)``: U (n, k), S (k,) descending, V (m, k); unpacks as three arrays.

    Attributes
    ----------
    spectrum : ndarray
        Every singular value computed (all min(n, m) of them for ``exact``,
        else S).
    info : SvdInfo
    """

    # No __slots__: instances carry spectrum and info besides the three fields.
    spectrum: np.ndarray
    info: SvdInfo

    @classmethod
    def make(cls, U, S, V, spectrum, info) -> SvdResult:
        """A result with its spectrum and info."""
        out = cls(U, S, V)
        out.spectrum = spectrum
        out.info = info
        return out


# -- planning ---------------------------------------------------------------------------------------


def choose_method(shape, k: int, *, dtype=np.float32, memory: int | None = None) -> tuple[str, str]:
    """The method ``method="auto"`` uses for an in-memory matrix of ``shape`` and rank ``k``, and why.

    Costs are counted in flops: the exact SVD of an r x M matrix (r = min side)
    ~ 4 r^2 M + 8 r^3; the Gram method ~ r^2 M in float64 (counted twice, the
    rate of float32) + 2 r^3 for the eigensolver plus a pass; the randomized
    method ~ 2 r M l per pass for an expected 6 passes (q = 2), l = k + p;
    the block Krylov method about 3.5 such passes plus the float64 Gram of
    its kept long arrays.

    Parameters
    ----------
    shape : (int, int)
        (n, m) of the matrix.
    k : int
        Rank.
    dtype : numpy dtype
        float64 data makes the Gram pass run at the data's own rate.
    memory : int, optional
        Bytes the method may allocate beyond the input (default: no limit);
        rules out the Gram method when its r x r float64 matrix does not fit,
        and the Krylov method when its kept long arrays (M x about 5 l / 3)
        and the rank-k product beside them do not.

    Returns
    -------
    method, reason : str
    """
    r, M = sorted(int(s) for s in shape)
    l = sketch_width(k, r)
    cost_exact = 4.0 * r * r * M + 8.0 * r**3
    cost_gram = 2.0 * r * r * M + 2.0 * r**3 + 2.0 * r * M * k
    cost_rand = 6 * 2.0 * r * M * l + 4.0 * M * l * l * 3
    # The block Krylov space reaches the same error in about 3.5 passes' worth of width l (10-12 passes of
    # width l / 3 on the benchmark matrices), plus its Gram of the kept Zs (up to 5 l / 3 wide, float64).
    cost_krylov = 3.5 * 2.0 * r * M * l + 2 * 2.0 * M * (5 * l / 3) ** 2
    if np.dtype(dtype) == np.float64:
        cost_gram /= 2  # float64 data: the Gram pass runs at the data's own rate
    if memory is not None and 8 * r * r > memory:
        cost_gram = np.inf
    if memory is not None and np.dtype(dtype).itemsize * M * (5 * l / 3 + k) > memory:
        cost_krylov = np.inf  # its kept long arrays (about 5 l / 3 columns) and Z_k beside them
    if l >= r or cost_exact <= min(cost_gram, cost_rand, cost_krylov):
        return "exact", f"k + p = {l} close to min(n, m) = {r}, or small: the exact SVD is cheapest"
    if cost_gram <= min(cost_rand, cost_krylov):
        return "gram", f"the {r} x {r} Gram matrix costs less than ~6 randomized passes of width {l}"
    if cost_krylov <= cost_rand:
        return "krylov", (
            f"a block Krylov space (~3.5 passes' worth of width {l}) over {r} x {M} costs less than "
            "the Gram or exact SVD and than ~6 randomized passes"
        )
    return "randomized", f"~6 passes of width {l} over {r} x {M} cost less than the Gram or exact SVD"


# -- the dispatch -----------------------------------------------------------------------------------


def run_method(
    op,
    k: int,
    method: str,
    *,
    oversample=None,
    power_iters="auto",
    seed: int = DEFAULT_SEED,
    max_iter=None,
    tol=None,
    factors: str = "USV",
):
    """Run one of the pass-based methods on a provider; factors in the caller's orientation, signs fixed.

    The one home of the steps every entry point shares: the algorithm, the
    transposition back (a provider of a tall B runs on A = B^T, so
    U_B = V_A and V_B = U_A) and :func:`~linbtf.linalg.kernels.svd_flip`.

    Parameters
    ----------
    op : Passes
        The provider (its ``info`` collects the accounting).
    k : int
        Rank, already checked.
    method : {"gram", "randomized", "krylov", "empca", "one-pass"}
    oversample, power_iters, max_iter, tol
        As :func:`truncated_svd`.
    seed : int
        Integer seed of the sketch (see :func:`linbtf.rng.seed_of`).
    factors : {"USV", "US"}
        ``"US"``: V may be None (skipped where that saves a pass).

    Returns
    -------
    U : ndarray, shape (n, k)
    S : ndarray, shape (k,), float64
    V : ndarray, shape (m, k), or None
    norm2 : float
        ||B||^2 as the provider summed it.
    """
    if method == "randomized" and tol is not None:
        U, S, V, norm2 = algorithms.adaptive_randomized_svd(op, k, tol=tol, power_iters=power_iters, seed=seed)
    elif method == "randomized":
        U, S, V, norm2 = algorithms.randomized_svd(op, k, oversample=oversample, power_iters=power_iters, seed=seed)
    elif method == "krylov":
        U, S, V, norm2 = algorithms.krylov_svd(op, k, oversample=oversample, power_iters=power_iters, seed=seed)
    elif method == "gram":
        U, S, V, norm2 = algorithms.gram_svd(op, k, factors="US" if factors == "US" and not op.transposed else "USV")
    elif method == "empca":
        U, S, V, norm2 = algorithms.empca(op, k, max_iter=max_iter, seed=seed)
    elif method == "one-pass":
        U, S, V, norm2 = algorithms.one_pass_svd(op, k, oversample=oversample)
    else:
        raise ArgumentError(
            f"method must be one of gram, randomized, krylov, empca, one-pass for a pass provider, got {method!r}"
        )
    return oriented(op, U, S, V, norm2)


def oriented(op, U, S, V, norm2: float):
    """An algorithm's factors in the caller's orientation (a provider of a tall B runs on A = B^T, so
    U_B = V_A and V_B = U_A), in the provider's dtype, signs fixed by
    :func:`~linbtf.linalg.kernels.svd_flip`; ``op.info.rank`` set."""
    if op.transposed:
        U, V = V, U
    U = np.ascontiguousarray(U, dtype=op.dtype)
    if V is None:
        U, _ = svd_flip(U, np.zeros((0, U.shape[1]), U.dtype))
    else:
        U, V = svd_flip(U, np.ascontiguousarray(V, dtype=op.dtype))
    op.info.rank = int(np.shape(S)[0])
    return U, np.asarray(S, dtype=np.float64), V, norm2


# -- entry point ------------------------------------------------------------------------------------


def _checked_matrix(B, mask, method):
    B = np.asarray(B)
    if B.ndim != 2:
        raise ShapeError(f"truncated_svd needs a matrix, got shape {B.shape}")
    if B.dtype != np.float32:
        B = B.astype(np.float64)
    if method not in METHODS:
        raise ArgumentError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != B.shape:
            raise ShapeError(f"mask shape {mask.shape} differs from the matrix shape {B.shape}")
        if method not in ("auto", "empca"):
            raise ArgumentError(f"missing entries (mask=) need method='empca' (or 'auto'), not {method!r}")
        if not mask.any():
            raise ShapeError("the mask observes no entry")
        if not np.all(np.isfinite(B[mask])):
            raise NonFiniteError("truncated_svd: observed entries hold NaN or Inf")
    elif not np.isfinite(B.sum(dtype=np.float64)):
        # One float64 sum (which cannot overflow for finite float32 data) instead of a
        # full boolean temporary; NaN and Inf propagate into it.
        raise NonFiniteError("truncated_svd: the matrix holds NaN or Inf")
    return B, mask


def truncated_svd(
    B,
    k: int | None = None,
    *,
    method: str = "auto",
    tol: float | None = None,
    oversample: int | None = None,
    power_iters: int | float | str = "auto",
    mask=None,
    max_iter: int | None = None,
    rng=DEFAULT_SEED,
    memory: int | None = None,
    backend: str = "numpy",
) -> SvdResult:
    """Leading singular triplets of an in-memory matrix.

    Parameters
    ----------
    B : array_like, shape (n, m)
        float32 stays float32 (accumulations that need it run in float64);
        other real types are computed in float64. Any shape: a tall B is
        worked on as its transpose.
    k : int, optional
        Rank, ``1 <= k <= min(n, m)`` (:func:`~linbtf.linalg.kernels.check_rank`).
        With ``tol`` it is the largest rank allowed (default min(n, m)).
    method : {"auto", "exact", "gram", "randomized", "krylov", "empca", "one-pass"}
        See the module notes; ``auto`` logs (logger ``linbtf.linalg``) and
        reports in ``info`` which one it picked (:func:`choose_method`).
    tol : float, optional
        Target relative Frobenius error in (0, 1): the rank grows until it is
        met (randomized blocked range finder; ``method`` must be ``auto`` or
        ``randomized``).
    oversample : int, optional
        Randomized: extra sketch columns p (default max(20, k // 5)).
    power_iters : float or "auto"
        Randomized: power iterations q, a multiple of 1/2 (2q + 2 passes;
        q = 1.5 makes five); ``"auto"`` stops after the first pass at which
        the predicted remaining decrease of the rank-k error is below 0.6 %
        of it (:data:`~linbtf.linalg.kernels.AUTO_POWER_RTOL`), at most 12.
    mask : array_like of bool, shape (n, m), optional
        EM-PCA: True where ``B`` is observed. Unobserved entries may hold
        anything, NaN included.
    max_iter : int, optional
        EM-PCA iteration cap (default 100, 500 with a mask).
    rng : numpy.random.Generator, int or None
        Seed of the random sketch (randomized) or start (EM-PCA), see
        :func:`linbtf.rng.as_generator`; default 0: the result is the same
        for the same data on every call.
    memory : int, optional
        Bytes ``auto`` may plan for beyond the input.
    backend : {"numpy", "torch", "torch-cuda", "auto"}
        Array backend of the passes (:mod:`linbtf.linalg.backends`); ``auto``
        measures the available ones on the pass shape and says why in
        ``info.reason``. The exact SVD runs LAPACK through numpy whatever the
        backend; ``mask=`` needs ``numpy`` (or ``auto``).

    Returns
    -------
    SvdResult
        ``U, S, V = truncated_svd(...)``: U (n, k) and V (m, k) orthonormal
        columns, S (k,) descending and non-negative, all of B's dtype; the
        largest-magnitude entry of each column of U is positive. Also
        ``.spectrum`` (every singular value computed; all min(n, m) for
        ``exact``) and ``.info`` (an :class:`SvdInfo`).

    Raises
    ------
    RankError
        k outside [1, min(n, m)].
    ArgumentError
        An unknown method, a bad ``tol``, ``power_iters`` or ``oversample``.
    ShapeError
        Not a matrix, a mask of another shape.
    NonFiniteError
        NaN or Inf (in the observed entries, with a mask).

    Examples
    --------
    >>> import numpy as np
    >>> from linbtf.linalg import truncated_svd
    >>> B = np.random.default_rng(0).standard_normal((50, 400)).astype(np.float32)
    >>> U, S, V = truncated_svd(B, 5, method="randomized", rng=0)
    >>> U.shape, V.shape, S.dtype
    ((50, 5), (400, 5), dtype('float32'))
    """
    t0 = time.perf_counter()
    B, mask = _checked_matrix(B, mask, method)
    if mask is not None:
        method = "empca"
    r = min(B.shape)
    if tol is not None:
        if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) or not 0 < tol < 1:
            raise ArgumentError(f"tol must be a number in (0, 1), got {tol!r}")
        if method not in ("auto", "randomized"):
            raise ArgumentError(f"tol= needs method 'randomized' (or 'auto'), not {method!r}")
        k = r if k is None else k
    k = check_rank(k, B.shape, name="rank")  # the one check of a fit's rank in memory (linbtf.fit has none)
    power_iters = check_power_iters(power_iters)
    seed = seed_of(rng)

    reason = ""
    if tol is not None:
        method, reason = "randomized", "tol= given: adaptive blocked range finder"
    elif method == "auto":
        method, reason = choose_method(B.shape, k, dtype=B.dtype, memory=memory)
        log.info("truncated_svd auto: %s (%s)", method, reason)
    from .backends.providers import check_backend, make_passes

    check_backend(backend, masked=mask is not None)
    info = SvdInfo(method=method, reason=reason)
    spectrum = None
    if method == "exact":
        # LAPACK is given B as it is (its divide and conquer is more than twice as fast on a tall
        # C-ordered matrix as on the Fortran-ordered transpose).
        W, s, Vt = small_svd(B)
        info.passes = 1
        U, S, V = W[:, :k], s[:k], Vt[:k].T
        U, V = svd_flip(np.ascontiguousarray(U), np.ascontiguousarray(V))
        spectrum = s.astype(np.float64)
        info.rank = k
    else:
        if mask is not None:
            op = MaskedArrayPasses(B, mask, info)
        else:
            l = (one_pass_width if method == "one-pass" else sketch_width)(k, min(B.shape), oversample=oversample)
            op, why = make_passes(B, info, backend=backend, l=l, transpose=method != "one-pass")
            if method == "krylov" and getattr(op, "on_device", False):
                # The kept long arrays of the Krylov space are host arrays: on a device, the randomized method.
                if reason:
                    method = info.method = "randomized"
                    why = "; ".join(x for x in (why, "on a device: randomized, not krylov") if x)
                else:
                    raise ArgumentError("method='krylov' runs on the CPU; use method='randomized' on a device")
            info.reason = "; ".join(x for x in (info.reason, why) if x)
        U, S, V, _ = run_method(
            op, k, method, oversample=oversample, power_iters=power_iters, seed=seed, max_iter=max_iter, tol=tol
        )
    dtype = B.dtype
    U, S, V = (np.ascontiguousarray(a, dtype=dtype) for a in (U, S, V))
    info.rank = S.shape[0]
    info.seconds = time.perf_counter() - t0
    return SvdResult.make(U, S, V, spectrum if spectrum is not None else S.astype(np.float64), info)
