"""Denoising demultiplexed images with a basis: projection, shrinkage, and the automatic choice.

References
----------
.. [1] W. James, C. Stein, "Estimation with quadratic loss", Proc. Fourth
   Berkeley Symposium on Mathematical Statistics and Probability, 1961.
.. [2] D. den Brok, C. Steinhausen, M. B. Hullin, R. Klein, "Multiplexed
   acquisition of bidirectional texture functions for materials", SPIE 9398,
   2015 (projection onto a basis).
"""

from __future__ import annotations

import numpy as np

from ...errors import AcquisitionError, ShapeError

__all__ = ["denoise", "DENOISE_METHODS"]

#: Methods of :func:`denoise`.
DENOISE_METHODS = ("auto", "project", "shrink", "wiener")


def _as_basis(U, S):
    from ...basis import Basis

    if isinstance(U, Basis):
        S = U.S if S is None else S
        U = U.U
    U = np.asarray(U)
    if U.ndim != 2 or U.shape[1] > U.shape[0]:
        raise ShapeError(f"a basis must be (n, k) with k <= n, got {U.shape}")
    return U, S


def _column_noise(noise_var, n: int, m: int, trailing) -> np.ndarray | str | None:
    """Noise variance per column (mean over rows): shape (m,); None or "estimate" as given."""
    if noise_var is None:
        return None
    if isinstance(noise_var, str):
        if noise_var != "estimate":
            raise AcquisitionError(f"noise_var must be a variance or 'estimate', got {noise_var!r}")
        return noise_var
    v = np.asarray(noise_var, dtype=np.float64)
    if v.ndim == 0:
        out = np.full(m, float(v))
    elif v.shape == (m,) or v.shape == trailing:
        out = v.reshape(m)
    elif v.shape == (n,) + trailing:
        out = v.reshape(n, m).mean(axis=0)
    else:
        raise ShapeError(f"noise_var of shape {v.shape} fits neither a scalar, {trailing} nor {(n,) + trailing}")
    if not np.isfinite(out).all() or (out < 0).any():
        raise AcquisitionError("noise_var must be finite and >= 0")
    return out


def _auto_keep(r2: np.ndarray, sigma2: np.ndarray, dof: int, block: int) -> np.ndarray:
    """Per column, the fraction of the part outside span U kept: positive-part James-Stein per block.

    In a block of texels the part outside span U holds ``dof`` noise values a
    texel (n - k) plus whatever of the material the basis cannot code; its
    expected energy is ``misfit + dof * sum(sigma^2)``. Keeping the fraction
    ``g = max(0, 1 - dof sum(sigma^2) / ||r||^2)`` is the positive-part
    James-Stein estimate of the misfit (James and Stein 1961), which has
    lower expected error than keeping r whole (the demultiplexed data) for
    more than four noise values a block, and removes r (projection) where the
    block is noise alone.
    """
    m = r2.size
    g = np.empty(m)
    for c0 in range(0, m, block):
        sl = slice(c0, min(m, c0 + block))
        tot = float(r2[sl].sum())
        expect = dof * float(sigma2[sl].sum())
        g[sl] = max(tot - expect, 0.0) / tot if tot > 0 else 0.0
    return g


def _estimate_noise(r2: np.ndarray, dof: int, block: int) -> np.ndarray:
    """Noise variance from the residual outside span U: a low quantile of the per-block estimates.

    A block's ``||r||^2 / (dof * size)`` over-estimates the noise by its misfit;
    where the basis fits, the misfit is near zero, so the 10th percentile of
    the blocks is used for every column (the noise is taken as uniform).
    """
    m = r2.size
    per = np.array([r2[c0 : c0 + block].mean() / dof for c0 in range(0, m, block)])
    return np.full(m, float(np.percentile(per, 10)))


def denoise(
    U,
    B,
    *,
    method: str = "auto",
    S=None,
    noise_var=None,
    block: int = 16,
    channel: str | None = None,
    return_info: bool = False,
):
    """Remove demultiplexing noise with a basis.

    Parameters
    ----------
    U : ndarray, shape (n, k), or Basis
        Orthonormal basis (e.g. trained on other materials); a
        :class:`~linbtf.basis.Basis` brings its singular values S and the
        channel it codes.
    B : ndarray, shape (n, ...)
        Demultiplexed data, one row per angle pair, any trailing shape
        (columns: the trailing axes flattened, e.g. texels).
    method : {"auto", "project", "shrink", "wiener"}
        - ``"auto"`` (default): ``"shrink"`` inside span U, and of the part
          outside span U the fraction ``max(0, 1 - (n - k) sigma^2 / ||r||^2)``
          kept per block of ``block`` columns (a positive-part James-Stein
          estimate): where the basis explains the data to within the noise
          the result is the shrinkage, where it does not (a material outside
          the training span, a log basis' misfit) the demultiplexed values are
          mostly kept. In expectation never worse than ``B`` itself, given B's
          true noise variance;
        - ``"project"``: the paper's ``U (U^T B)``: noise outside span U is
          removed, noise inside is kept whole, however weak the signal along
          a basis vector; so is every part of the material the basis cannot code;
        - ``"shrink"``: per-coefficient Wiener shrinkage with an empirical
          prior: coefficient row i of ``X = U^T B`` is scaled by
          ``P_i / (P_i + sigma_j^2)``, with P_i the mean signal power of row i
          (its mean square minus the noise) and sigma_j^2 the noise variance
          of column j; weak directions are shrunk towards zero;
        - ``"wiener"``: the same with the basis' singular values as the prior,
          ``P_i = c S_i^2``, c matching the total signal power of the data:
          smoother where the data alone give a poor estimate of P_i (few
          columns).
    S : ndarray, shape (k,), optional
        Singular values of the basis' training data (``"wiener"``).
    noise_var : float, ndarray or "estimate"
        Noise variance of B: a scalar, per column (m,) or per value
        (n, ...) (averaged over rows: the shrinkage treats noise as white
        along the basis); for demultiplexed captures the demultiplexing's
        own, :func:`demultiplexed_variance` of the pattern matrix and the
        captures' variance. Required by every method but ``"project"``: an
        estimate from B alone counts what the basis cannot code as noise
        (on the psm photographs with a 3-vector basis of the other objects
        it came out 2.7-6.2x the true variance, and ``"auto"`` then returned
        up to 1.44x the demultiplexed error, where the known variance gives
        0.94-0.97x). ``"estimate"`` asks for that estimate anyway: the
        residual outside span U, ``||B - U X||^2 / ((n - k) m)``, for
        ``"shrink"`` and ``"wiener"``, and for ``"auto"`` the 10th percentile
        of it over the blocks (the blocks the basis fits best).
    block : int
        ``"auto"``: columns per block that share one decision (default 16;
        1 decides per texel, with more variance).
    channel : str, optional
        The data's channel (e.g. ``"Y"``); refused when the Basis codes
        another (a log Y basis for linear captures).
    return_info : bool
        Also return a dict: the method, the noise used, and for ``"auto"`` the
        mean fraction of the part outside span U kept (``mean_kept``).

    Returns
    -------
    ndarray, shape like B, float32
        (and the info dict when ``return_info``)

    Raises
    ------
    AcquisitionError
        NaN/Inf in B (e.g. demultiplexed with ``on_saturated="nan"``: mask
        those columns first), a noise estimate that needs k < n, a basis of
        another channel.
    """
    from ..checks import check_channel

    if method not in DENOISE_METHODS:
        raise AcquisitionError(f"unknown denoising method {method!r}; choose from {DENOISE_METHODS}")
    if isinstance(block, bool) or not isinstance(block, (int, np.integer)) or block < 1:
        raise AcquisitionError(f"block must be a positive integer, got {block!r}")
    check_channel(U, channel, "the data to denoise")
    U, S = _as_basis(U, S)
    B = np.asarray(B)
    n, k = U.shape
    if B.ndim < 1 or B.shape[0] != n:
        raise ShapeError(f"data of shape {B.shape} does not fit a basis with {n} rows")
    trailing = B.shape[1:]
    B2 = B.reshape(n, -1).astype(np.float32, copy=False)
    if not np.isfinite(B2).all():
        raise AcquisitionError(f"{int((~np.isfinite(B2)).sum())} values to denoise are NaN or Inf")
    U = U.astype(np.float32, copy=False)
    X = U.T @ B2
    info = {"method": method, "k": k}
    if method == "project":
        out = (U @ X).reshape(B.shape)
        return (out, info) if return_info else out
    m = B2.shape[1]
    sigma2 = _column_noise(noise_var, n, m, trailing)
    if sigma2 is None:
        raise AcquisitionError(
            f"denoise(method={method!r}) needs the noise variance of the data: pass noise_var= (for "
            "demultiplexed captures demultiplexed_variance(M, capture variance)); noise_var='estimate' "
            "estimates it from the data, which counts the basis' misfit as noise and can make the result "
            "worse than the input"
        )
    R = None
    if method == "auto":
        if k >= n:
            # nothing outside span U: the part to keep is empty, auto is the shrinkage
            r2 = np.zeros(m)
        else:
            R = B2 - U @ X
            r2 = np.einsum("ij,ij->j", R, R, dtype=np.float64)
    if isinstance(sigma2, str):
        if k >= n:
            raise AcquisitionError("cannot estimate the noise from a basis that spans everything; pass noise_var")
        if method == "auto":
            sigma2 = _estimate_noise(r2, n - k, block)
            info["noise"] = "estimated (10th percentile of the blocks' residuals)"
        else:
            resid = float(np.sum(B2.astype(np.float64) ** 2) - np.sum(X.astype(np.float64) ** 2))
            sigma2 = np.full(m, max(resid, 0.0) / ((n - k) * m))
            info["noise"] = "estimated (residual outside span U)"
    else:
        info["noise"] = "given"
    info["noise_var_mean"] = float(sigma2.mean())
    power = np.mean(X.astype(np.float64) ** 2, axis=1) - sigma2.mean()  # (k,)
    if method in ("shrink", "auto"):
        prior = np.maximum(power, 0.0)
    else:
        if S is None:
            raise AcquisitionError("method 'wiener' needs the basis' singular values S (or a Basis)")
        S = np.asarray(S, dtype=np.float64)
        if S.shape != (k,) or not np.isfinite(S).all():
            raise ShapeError(f"singular values of shape {S.shape} do not fit a basis of {k} vectors")
        prior = S**2 * (np.maximum(power, 0.0).sum() / max(float(np.sum(S**2)), np.finfo(float).tiny))
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = prior[:, None] / (prior[:, None] + sigma2[None, :])
    factor = np.where(np.isfinite(factor), factor, 1.0).astype(np.float32)  # no noise, no prior: keep
    out = U @ (X * factor)
    if R is not None:
        g = _auto_keep(r2, sigma2, n - k, int(block))
        out += R * g.astype(np.float32)[None, :]
        info["mean_kept"] = float(g.mean())
    out = out.reshape(B.shape)
    return (out, info) if return_info else out
