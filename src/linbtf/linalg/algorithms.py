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
    rank-l model; the short-side Y = A P through its own, whose eigenvalues
    are those of A P, the model A P P^T. So every pass after the first ends
    with a model whose rank-k error comes free, and ``power_iters="auto"``
    stops after the pass at which another no longer pays: q may be a half
    (2q + 2 passes, odd where the last pass is Y = A P).
``gram_svd``
    Eigenvectors of ``A A^T`` accumulated over column blocks in float64
    (one pass), then the right factor from Z = A^T U and the small SVD of
    U^T A (the paper's re-factorisation, docs/architecture.md section 2.3; a second pass): V is
    orthonormal without dividing by S, which would amplify float32 round-off
    by sigma_1 / sigma_i. Exact for the leading components; it loses those
    below about sqrt(eps_64) sigma_1.
``empca``
    Roweis' EM-PCA (1998): alternating least squares, two passes per
    iteration; with a masked provider, missing entries are imputed from the
    current model at each iteration (EM for missing data).
``one_pass_svd``
    One read of the data: a rank-l model of the columns seen so far,
    updated a group of :data:`~linbtf.linalg.kernels.UPDATE_COLUMNS`
    columns at a time (the incremental SVD of Brand 2006; sequential
    Karhunen-Loeve, Levy and Lindenbaum 2000), each group's coefficients
    kept as a long array and carried to the final basis by the small
    rotations of the later updates. For data bound by the read, not the
    products (a cold disk, an object store).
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
.. [5] Brand, "Fast low-rank modifications of the thin singular value
   decomposition", Linear Algebra Appl. 415(1), 2006.
.. [6] Levy, Lindenbaum, "Sequential Karhunen-Loeve basis extraction and its
   application to images", IEEE Trans. Image Process. 9(8), 2000.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ArgumentError
from .incremental import IncrementalSvd
from .kernels import (
    MAX_POWER_ITERS,
    check_power_iters,
    converged,
    cross_gram64,
    gram_orthonormalizer,
    one_pass_width,
    orthonormalize,
    rank_k_error,
    sketch_rows,
    sketch_width,
    small_svd,
    top_eigh,
)

__all__ = [
    "range_finder",
    "randomized_svd",
    "krylov_svd",
    "gram_svd",
    "empca",
    "adaptive_randomized_svd",
    "one_pass_svd",
    "one_pass_svds",
    "Range",
]


@dataclass
class Range:
    """What :func:`range_finder` found, ending on a product with A^T or with A.

    After a product with A^T (``right=False``): A ~ Q Q^T A = Q M^T P^T, with
    Z = A^T Q = P M. After a product with A (``right=True``, a half
    iteration): A ~ A P P^T = Q M P^T, with Y = A P = Q M.

    Attributes
    ----------
    Q : ndarray, shape (r, l)
        Orthonormal basis of the range of A (of A P when ``right``).
    P : long array, shape (M, l)
        Orthonormal to eps cond(Z) (provider-owned).
    M : ndarray, shape (l, l), float64
    norm2 : float
        ||A||^2.
    right : bool
        Whether the model is A P P^T (the last pass was Y = A P).
    """

    Q: np.ndarray
    P: object
    M: np.ndarray
    norm2: float
    right: bool = field(default=False, kw_only=True)


def _orth_short(op):
    """The provider's orthonormalisation of short-side arrays (an optional hook), else the kernel's."""
    return getattr(op, "orthonormalize_short", orthonormalize)


def _orth_short_values(op, Y):
    """Q, R of a short-side array Y = Q R, and Y's singular values (free from a provider's Gram QR)."""
    hook = getattr(op, "orthonormalize_short", None)
    if hook is not None:
        return hook(Y, values=True)
    Q, R = orthonormalize(Y)
    return Q, R, np.linalg.svd(R, compute_uv=False)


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

    The passes alternate: the sketch Y = A Omega, then Z = A^T Q, Y = A P,
    Z = A^T Q, ... (Q, P the orthonormalised Y, Z). After every pass but the
    first there is a model of A: ``Q Q^T A`` after a Z (Q^T A = Z^T, no
    further pass), ``A P P^T`` after a Y (A P = Y); each pass raises the
    power of A A^T that filters the sketch by one half (the error of pass
    t + 1 decays like (sigma_{k+1} / sigma_j)^t), and each model is at least
    as good as the one before (the rank-k truncation of Q Q^T A is the best
    rank-k model with columns in span(Q), that of A P P^T the best with rows
    in span(P) = span(A^T Q)). So the range finder may stop after any pass:
    an odd number of passes is a half iteration.

    Parameters
    ----------
    op : Passes
        The data, A of shape (r, M).
    k : int
        Target rank: the automatic stop watches the rank-k error.
    l : int
        Sketch width k + p, at most r.
    power_iters : float or "auto"
        q power iterations, a multiple of 1/2: 2q + 2 passes in all with the
        final factors (q = 1.5: five passes, ending on Y = A P).
        ``"auto"`` stops after the first pass at which the predicted
        remaining decrease of the rank-k error is below
        :data:`~linbtf.linalg.kernels.AUTO_POWER_RTOL` (0.6 %) of it (see
        :func:`_stop`), after at most
        :data:`~linbtf.linalg.kernels.MAX_POWER_ITERS` iterations.
    seed : int
        Seed of the sketch (:func:`~linbtf.linalg.kernels.sketch_rows`).

    Returns
    -------
    Range
        ``op.info.history`` holds the rank-k error estimate after each pass
        from the second on, ``op.info.power_iters`` the iterations run
        ((passes - 2) / 2, a half for an odd number of passes).
    """
    power_iters = check_power_iters(power_iters)
    auto = power_iters == "auto"
    # Passes after the sketch: odd ones are Z = A^T Q, even ones Y = A P.
    last = 2 * (MAX_POWER_ITERS if auto else power_iters) + 1
    info = op.info
    orth = _orth_short(op)
    Y, norm2 = op.sketch(l, seed)
    Q, _ = orth(Y)
    del Y
    t = 0
    while True:
        Z, G = op.rmatmul(Q)
        t += 1
        P, M, s = _orth_long(op, Z, G)
        del Z
        if _stop(info, rank_k_error(s, k, norm2), t, last, auto):
            found = Range(Q, P, M, norm2)
            break
        Y = op.matmul(P)
        t += 1
        Q, R, sy = _orth_short_values(op, Y)
        del Y
        # Y = Q R: its singular values are those of A P, the model A P P^T.
        if _stop(info, rank_k_error(sy, k, norm2), t, last, auto):
            found = Range(Q, P, R, norm2, right=True)
            break
        del P  # the next Z replaces it
    info.power_iters = (t - 1) // 2 if t % 2 else (t - 1) / 2
    return found


def _stop(info, err: float, t: int, last: int, auto: bool) -> bool:
    """Record the rank-k error after pass t + 1; whether the range finder stops there.

    The automatic stop compares each model with those of the same kind, two
    passes apart (a Z with the Zs, a Y with the Ys): a whole iteration's
    decrease, extrapolated as :func:`~linbtf.linalg.kernels.converged` does.
    After a Z this is the rule of whole iterations exactly; after a Y it is
    the same rule one pass earlier, on the Ys' own sequence. So ``"auto"``
    never makes more passes than with whole iterations only, and stops one
    pass earlier where the Ys have converged first.
    """
    _record(info, err)
    same_kind = info.history[len(info.history) - 1 :: -2][::-1]
    return t >= last or (auto and converged(same_kind))


def _record(info, err: float) -> None:
    """The rank-k error estimate after a pass: into the history, and as the current estimate."""
    info.history.append(err)
    info.error_estimate = err


def _factors(op, rng_: Range, k: int):
    """U, S, V of the range's model, from one small SVD and one product with the long array.

    P is orthonormal only to eps cond(Z); a second Gram step (no pass over A)
    gives C2 with P2 = P C2 orthonormal to rounding, P = P2 M2. After a Z:
    ``Q^T A = (M2 M)^T P2^T``; after a Y: ``A P2 = Y C2 = Q (M C2)``. The
    small SVD W S Vm^T of that l x l factor gives U = Q W and
    V = P2 Vm = P (C2 Vm): P2 itself is never formed.
    """
    orth = gram_orthonormalizer(op.gram(rng_.P))
    l = rng_.M.shape[0]
    # None only for a numerically rank-deficient P, which P, orthonormalised already, is not.
    C2, M2 = (np.eye(l), np.eye(l)) if orth is None else orth[:2]
    W, S, Vmt = small_svd(rng_.M @ C2 if rng_.right else (M2 @ rng_.M).T)
    U = rng_.Q @ W[:, :k].astype(rng_.Q.dtype)
    V = op.to_array(op.apply(rng_.P, C2 @ Vmt[:k].T))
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


def krylov_svd(
    op, k: int, *, oversample: int | None = None, block: int | None = None, power_iters="auto", seed: int = 0
):
    """Rank-k SVD from a block Krylov space (block Lanczos with full re-orthogonalisation).

    Musco and Musco's block Krylov iteration (2015) in the form of block
    Lanczos: the space ``K = [Q_0, Q_1, ...]`` of ``Q_0 = orth(A Omega)`` and
    ``Q_{i+1} = orth((I - K K^T) A P_i)``, ``P_i = orth(A^T Q_i)``, spans
    ``[A Omega, (A A^T) A Omega, ...]``. Each block costs two passes of width
    b, and its ``Z_i = A^T Q_i`` is kept: with K orthonormal,
    ``A^T K = [Z_0, Z_1, ...]``, so the rank-k model ``(K K^T A)_k`` (the
    Rayleigh-Ritz step) and its error come from the float64 Gram matrix of the
    kept Zs, without another pass. A polynomial of degree 2q + 1 in A, where
    simultaneous iteration (:func:`randomized_svd`) keeps only its top power:
    on the benchmark matrices (benchmarks/svd.py) the same error as 2q + 2
    passes of width l = k + p takes about half the flops.

    Parameters
    ----------
    op : Passes
        A of shape (r, M); its long arrays must be NumPy arrays (the in-memory
        providers): the kept Zs are summed over in this function.
    k : int
    oversample : int, optional
        p: the space grows to at least l = k + p columns before it may stop.
    block : int, optional
        Block width b (default ``max(min(l, 64), ceil(l / 3))``: narrower
        blocks reach the same error with fewer flops but more, slower steps).
    power_iters : int or "auto"
        Blocks added after the first (2q + 2 passes of width b); ``"auto"``
        stops with the rule of :func:`range_finder` (predicted further
        decrease of the rank-k error below 0.6 % of it), at most
        :data:`~linbtf.linalg.kernels.MAX_POWER_ITERS`, and when the space
        would outgrow min(r, M) columns.
    seed : int

    Returns
    -------
    U, S, V, norm2
        As :func:`randomized_svd`.

    References
    ----------
    .. [1] Musco, Musco, "Randomized block Krylov methods for stronger and
       faster approximate singular value decomposition", NIPS 28, 2015.
    .. [2] Golub, Underwood, "The block Lanczos method for computing
       eigenvalues", Mathematical Software III, 1977.
    .. [3] Giraud, Langou, Rozloznik, van den Eshof, "Rounding error analysis
       of the classical Gram-Schmidt orthogonalization process", Numer.
       Math. 101, 2005.
    """
    r, M = op.shape
    power_iters = check_power_iters(power_iters)
    if not isinstance(power_iters, (int, str)):
        raise ArgumentError(f"method 'krylov' adds whole blocks, got power_iters={power_iters!r}")
    auto = power_iters == "auto"
    q_max = MAX_POWER_ITERS if auto else power_iters
    l = sketch_width(k, r, oversample=oversample)
    b = int(block) if block is not None else max(min(l, 64), -(-l // 3))
    if not 1 <= b <= r:
        raise ArgumentError(f"block must be in [1, {r}], got {block!r}")
    info = op.info
    orth = _orth_short(op)
    Y, norm2 = op.sketch(b, seed)
    Q, _ = orth(Y)
    del Y
    # K^T = [Q_0, Q_1, ...]^T in one array, a block of rows at a time: only the pages written are
    # resident (K itself, row-major, would touch every row's pages from the first block on).
    KT = np.empty((min(r, M, b * (q_max + 1)), r), dtype=Q.dtype)
    KT[:b] = Q.T
    # The kept Zs by C-ordered row panels: the final Z_k is built a panel at a time while the panels
    # are freed (peak memory). An F-ordered product (the swapped A^T Y) is copied into them; a
    # C-ordered one is kept as views of its rows, freed with the last of its panels.
    panels = [(r0, min(r0 + KRYLOV_PANEL_ROWS, M)) for r0 in range(0, M, KRYLOV_PANEL_ROWS)]
    Zp = [[] for _ in panels]
    w, blocks = 0, []
    G = np.zeros((0, 0))
    tol = 64 * float(np.finfo(Q.dtype).eps)
    while True:
        Z, Gz = op.rmatmul(Q)
        if not isinstance(Z, np.ndarray):
            raise ArgumentError(
                "method 'krylov' runs in memory on the CPU (the kept long arrays are NumPy arrays); "
                "use method='randomized' here"
            )
        if blocks:
            X = sum(cross_gram64(zp, Z[r0:r1]) for zp, (r0, r1) in zip(Zp, panels))
            G = np.block([[G, X], [X.T, Gz]])
        else:
            G = Gz
        blocks.append(Z.shape[1])
        w += Q.shape[1]
        # The singular values of K^T A from G's eigenvalues (values only; below k columns all of them).
        _record(info, rank_k_error(np.sqrt(np.clip(np.linalg.eigvalsh(G)[::-1], 0, None)), k, norm2))
        full = w + b > KT.shape[0]
        last = len(blocks) - 1 >= q_max or full or (auto and w >= l and converged(info.history))
        for zp, (r0, r1) in zip(Zp, panels):
            zp.append(np.ascontiguousarray(Z[r0:r1]))
        del Z  # its rows live on in the panels
        if last:
            break
        # P = Z C, orthonormal: built from the panels into a C-ordered array, the layout the next product
        # reads without a copy.
        orth_z = gram_orthonormalizer(Gz)
        if orth_z is None:  # numerically rank deficient: Householder
            P = orthonormalize(np.vstack([zp[-1] for zp in Zp]))[0]
        else:
            Cz = orth_z[0].astype(Q.dtype)
            P = np.empty((M, blocks[-1]), dtype=Q.dtype)
            for zp, (r0, r1) in zip(Zp, panels):
                np.matmul(zp[-1], Cz, out=P[r0:r1])
        Y = op.matmul(P)
        del P
        Kt = KT[:w]
        Y -= Kt.T @ (Kt @ Y)
        Q, _ = orth(Y)
        del Y
        # Where A P lies nearly in span(K) (a flat tail of the spectrum) the normalisation magnifies what
        # the projection left of K: then once more, which leaves rounding ("twice is enough", Giraud et
        # al. 2005). Checked, not done always: the check is the first half of the work.
        C = Kt @ Q
        if np.abs(C).max() > tol:
            Q -= Kt.T @ C
            Q, _ = orth(Q)
        KT[w : w + Q.shape[1]] = Q.T
    info.power_iters = len(blocks) - 1
    # The Rayleigh-Ritz step: the top k eigenvectors W of G = (A^T K)^T (A^T K) give U_k = K W, and
    # Z_k = A^T U_k = sum_i Z_i W_i; the shared factor step makes V orthonormal to rounding.
    kk = min(k, w)
    _, W = top_eigh(G, kk, overwrite=True)
    Uk = np.ascontiguousarray(KT[:w].T @ W.astype(KT.dtype))
    del KT
    Ws = np.split(W.astype(Q.dtype), np.cumsum(blocks)[:-1])
    Zk = np.empty((M, kk), dtype=Q.dtype)
    for i, (r0, r1) in enumerate(panels):
        Zk[r0:r1] = sum(zi @ wi for zi, wi in zip(Zp[i], Ws))
        Zp[i] = None
    del Ws
    # K is orthonormal to rounding only where every block was well conditioned; where the space nearly
    # fills min(r, M) it may not be. U_k = U R with U orthonormal and A^T U = Z_k R^-1 (R ~ I).
    # Z_k R^-1 is orthonormalised from its Gram R^-T G_k R^-1, so that R^-1 and the orthonormaliser
    # are applied to Z_k in one product.
    Uk, R = orth(Uk)
    Rinv = np.linalg.inv(R)
    orth_k = gram_orthonormalizer(Rinv.T @ op.gram(Zk) @ Rinv)
    if orth_k is None:  # numerically rank deficient: Householder
        P, Mk = op.qr(op.apply(Zk, Rinv))
    else:
        P, Mk = op.apply(Zk, Rinv @ orth_k[0]), orth_k[1]
    return (*_factors(op, Range(Uk, P, Mk, norm2), kk), norm2)


#: Rows of a panel of the Krylov method's kept long arrays.
KRYLOV_PANEL_ROWS = 4096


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
    Z, Gz = op.rmatmul(U)  # Z = A^T U = P M: U^T A = M^T P^T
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
        Z, G = op.rmatmul(C)  # E-step: Z = X^T = A^T C
        if masked:
            err = op.impute(C, op.to_array(Z))
        else:
            # C orthonormal: ||A - C C^T A||^2 = ||A||^2 - ||X||^2.
            err = float(np.sqrt(max(norm2 - float(np.trace(G)), 0.0) / norm2)) if norm2 > 0 else 0.0
        info.history.append(err)
        if abs(prev - err) <= rtol * max(err, 1e-30) or it >= max_iter:
            break
        prev = err
        C, _ = orth(op.matmul(Z))  # M-step
        it += 1
    info.power_iters = it
    info.error_estimate = err
    Z, G = op.rmatmul(C)
    P, M, _ = _orth_long(op, Z, G)
    U, S, V = _factors(op, Range(C, P, M, norm2), k)
    return U, S, V, norm2


def adaptive_randomized_svd(op, k_max: int, *, tol: float, block: int | None = None, power_iters=1, seed: int = 0):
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
        Power iterations per block ("auto" means 1 here; whole iterations only).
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
    if not isinstance(q, int):
        raise ArgumentError(
            f"the adaptive range finder (tol=) runs whole power iterations per block, got power_iters={power_iters!r}"
        )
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


def one_pass_svd(op, k: int, *, oversample: int | None = None):
    """Rank-k SVD from one read of the data: an incremental SVD over column groups.

    The model ``A_seen ~ U diag(S) V^T`` (rank l) is updated with each group
    of :data:`~linbtf.linalg.kernels.UPDATE_COLUMNS` columns as Brand (2006)
    does, the rank-l SVD of ``[U diag(S), A_j]``, here from its small Gram
    matrix (:meth:`IncrementalSvd._update`: GEMMs in the data's dtype,
    float64 for the small matrices; Householder where the model is rank
    deficient). Each group's coefficients ``U_new^T A_j`` go into a long
    array; the l x l rotations of later updates carry them to the final
    basis (:meth:`Passes.apply_rows`, no pass), and the rank-k factors follow
    from that long array's Gram, as in the other methods.

    Each update drops what lies beyond the l-th singular value of the model
    so far, so l is larger than the other methods' sketch
    (:func:`~linbtf.linalg.kernels.one_pass_width`). The error estimate is
    ``||A||^2 - ||X_k||^2`` over ``||A||^2`` (X the coefficients in the final
    basis, its rank-k truncation): exact where every group's coefficients
    survive the later rotations, a little low by what the rotations drop
    (measured within 1 % of the true error, tests/test_onepass.py). The
    result does not depend on the providers' block widths beyond rounding:
    the updates run on a fixed grid of columns. No randomness.

    Parameters
    ----------
    op : Passes
        A of shape (r, M), with ``stream`` and ``apply_rows``; any aspect
        ratio (the providers stream the caller's own columns: U is r x l in
        memory, the coefficients an M x l long array).
    k : int
    oversample : int, optional
        l - k (default max(20, k // 2)).

    Returns
    -------
    U, S, V, norm2
        As :func:`randomized_svd`.
    """
    r, M = op.shape
    l = one_pass_width(k, min(r, M), oversample=oversample)
    state = IncrementalSvd(r, l)
    (U, S, V, norm2), err = _one_pass_factors(op, state, op.stream(state.step, l), k)
    op.info.error_estimate = err
    op.info.history.append(err)
    op.info.power_iters = 0
    return U, S, V, norm2


def one_pass_svds(op, k: int, *, oversample: int | None = None) -> list:
    """:func:`one_pass_svd` of every channel of a multi-channel provider, from one read of each block.

    The provider's ``stream_channels(steps, l)`` reads each column block once
    (all its channels, converted to the fitting colour model once) and feeds
    channel c's block to ``steps[c]``, each channel's own incremental SVD;
    the factors of each channel follow from its long array as in
    :func:`one_pass_svd`, so they equal that method's run channel by channel
    (the same updates on the same blocks).

    Parameters
    ----------
    op : Passes
        A provider of C matrices of shape (r, M) (``op.shape``; their names
        in ``op.channels``), with ``stream_channels`` and ``apply_rows``.
    k : int
    oversample : int, optional
        As :func:`one_pass_svd`.

    Returns
    -------
    list of ((U, S, V, norm2), error_estimate)
        One per channel, in the provider's order.
    """
    r, M = op.shape
    l = one_pass_width(k, min(r, M), oversample=oversample)
    states = [IncrementalSvd(r, l) for _ in op.channels]
    Zs = op.stream_channels([s.step for s in states], l)
    op.info.power_iters = 0
    return [_one_pass_factors(op, s, Z, k) for s, Z in zip(states, Zs)]


def _one_pass_factors(op, state: IncrementalSvd, Z, k: int):
    """((U, S, V, norm2), error estimate) from one channel's streamed long array and final model."""
    Z = op.apply_rows(Z, state.to_final())
    norm2 = state.norm2
    P, M, s = _orth_long(op, Z, op.gram(Z))
    U = np.ascontiguousarray(state.U)
    return (*_factors(op, Range(U, P, M, norm2), k), norm2), rank_k_error(s, k, norm2)
