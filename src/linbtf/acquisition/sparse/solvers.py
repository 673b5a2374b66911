"""Filling in a BTF from its measured rows through a basis: eq. (1), Tikhonov and MAP.

References
----------
.. [1] G. H. Golub, M. Heath, G. Wahba, "Generalized cross-validation as a
   method for choosing a good ridge parameter", Technometrics 21, 1979.
.. [2] P. C. Hansen, "Analysis of discrete ill-posed problems by means of the
   L-curve", SIAM Review 34, 1992.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ...basis import Basis, proper_variance
from ...btf import Btf
from ...deprecation import renamed_keyword
from ...errors import AcquisitionError, SamplingError, ShapeError
from ...linalg.kernels import column_blocks
from ...sampling import Sampling
from ..checks import EPS32, basis_parts, check_channel, check_measured, check_rows, check_sampling
from .conditioning import kappa_of

__all__ = ["reconstruct", "reconstruct_btf", "coefficient_prior", "RECONSTRUCT_METHODS"]

RECONSTRUCT_METHODS = ("pinv", "tikhonov", "map")


def _gcv_lambda(sv: np.ndarray, energy: np.ndarray, perp: float, s: int, grid: np.ndarray) -> float:
    """GCV (Golub, Heath, Wahba 1979) over a grid of lambdas, all columns sharing lambda.

    ``GCV(l) = ||(I - H_l) B~||^2 / tr(I - H_l)^2`` with ``H_l = A (A^T A + l)^-1 A^T``;
    in the SVD, the residual is ``sum_i (l / (s_i^2 + l))^2 E_i + E_perp``.
    """
    g = sv[None, :] ** 2
    filt = grid[:, None] / (g + grid[:, None])  # 1 - filter factor
    res = (filt**2 * energy[None, :]).sum(axis=1) + perp
    trace = (s - sv.size) + filt.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        gcv = res / trace**2
    gcv[~np.isfinite(gcv)] = np.inf
    return float(grid[int(np.argmin(gcv))])


def _lcurve_lambda(sv: np.ndarray, energy: np.ndarray, perp: float, grid: np.ndarray) -> float:
    """The corner of the L-curve (Hansen 1992): the point of largest curvature of
    (log residual norm, log solution norm) over the lambda grid."""
    g = sv[None, :] ** 2
    lam = grid[:, None]
    res = ((lam / (g + lam)) ** 2 * energy[None, :]).sum(axis=1) + perp
    sol = ((sv[None, :] / (g + lam)) ** 2 * energy[None, :]).sum(axis=1)
    x, y, t = 0.5 * np.log(res), 0.5 * np.log(sol), np.log(grid)
    dx, dy = np.gradient(x, t), np.gradient(y, t)
    ddx, ddy = np.gradient(dx, t), np.gradient(dy, t)
    with np.errstate(divide="ignore", invalid="ignore"):
        curv = (dx * ddy - ddx * dy) / (dx**2 + dy**2) ** 1.5
    curv[~np.isfinite(curv)] = -np.inf
    inner = slice(2, -2)  # finite differences are one-sided at the ends
    return float(grid[inner][int(np.argmax(curv[inner]))])


def _evidence_alpha(
    sv: np.ndarray, energy: np.ndarray, perp: float, s: int, m: int, grid: np.ndarray
) -> tuple[float, float]:
    """Type-II maximum likelihood of (c, alpha) for ``b ~ N(0, c (A' A'^T + alpha I))``, m columns.

    The covariance has eigenvalues ``c (s_i^2 + alpha)`` along the left
    singular vectors of A' and ``c alpha`` on the rest; c is profiled out in
    closed form, alpha searched on the grid.
    """
    g = sv[None, :] ** 2
    a = grid[:, None]
    c = ((energy[None, :] / (g + a)).sum(axis=1) + perp / grid) / (m * s)
    nll = np.log(g + a).sum(axis=1) + (s - sv.size) * np.log(grid) + s * np.log(c)
    i = int(np.argmin(nll))
    return float(grid[i]), float(c[i])


def coefficient_prior(U, matrices) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the training data's coefficients over a basis: the prior of the regularised solves.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
    matrices : iterable of ndarray, each (n, m_i)
        Training data in the basis' channel (e.g. the log Y matrices the basis
        was trained on).

    Returns
    -------
    mean, var : ndarray, shape (k,) each, float64
        Over all training columns, ``X = U^T B``. Pass them as
        ``prior_mean=`` and ``prior_var=`` to :func:`reconstruct` (or store them
        in ``basis.meta["coefficient_mean"]`` / ``["coefficient_var"]``).
    """
    U64, _, _ = basis_parts(U)
    n, k = U64.shape
    total, sq, count = np.zeros(k), np.zeros(k), 0
    for B in matrices:
        B = np.asarray(B)
        if B.ndim != 2 or B.shape[0] != n:
            raise ShapeError(f"a training matrix of shape {B.shape} does not fit a basis with {n} rows")
        for cols in column_blocks(*B.shape):
            X = U64.T @ np.asarray(B[:, cols], dtype=np.float64)
            total += X.sum(axis=1)
            sq += np.einsum("ij,ij->i", X, X)
            count += X.shape[1]
    if count == 0:
        raise ShapeError("coefficient_prior needs at least one training column")
    mean = total / count
    return mean, proper_variance(sq / count - mean**2)


def _prior(U, k: int, S, prior_mean, prior_var, *, method: str, s: int) -> tuple[np.ndarray, np.ndarray | None, str]:
    """(mean x0 (k,), prior standard deviations tau (k,) or None, where they came from).

    Without any prior mean, Tikhonov and MAP from ``s < k`` measured rows are refused: a penalty
    towards x = 0 fills the unmeasured directions with the zero material (in log Y a uniform grey
    of luminance 1): 0.99 relative error on a 96-light photometric set, where the nearest measured
    image gave 0.37.
    """
    meta = U.meta if isinstance(U, Basis) else {}
    source = []
    if prior_mean is None and meta.get("coefficient_mean") is not None:
        prior_mean = meta["coefficient_mean"]
        source.append("mean from the basis' meta")
    if prior_var is None and meta.get("coefficient_var") is not None:
        prior_var = meta["coefficient_var"]
        source.append("variances from the basis' meta")
    if prior_mean is None:
        if method in ("tikhonov", "map") and s < k:
            raise AcquisitionError(
                f"{method} from {s} measured rows with {k} basis vectors and no prior mean centres the "
                "unmeasured part on zero; pass a Basis that carries its training data's prior (linbtf.basis.train "
                "and train_gram record it), prior_mean= and prior_var= (coefficient_prior of the training data), "
                f"measure at least {k} rows, or use method='pinv'"
            )
        x0 = np.zeros(k)
        source.append("zero mean")
    else:
        x0 = np.asarray(prior_mean, dtype=np.float64).reshape(-1)
        if x0.shape != (k,) or not np.isfinite(x0).all():
            raise AcquisitionError(f"the prior mean must be {k} finite numbers, got shape {x0.shape}")
    if prior_var is not None:
        v = np.asarray(prior_var, dtype=np.float64).reshape(-1)
        if v.shape != (k,) or not (np.isfinite(v).all() and (v > 0).all()):
            raise AcquisitionError(f"prior variances must be {k} positive values, got shape {v.shape}")
        tau = np.sqrt(v)
    else:
        tau = None if S is None else np.asarray(S, dtype=np.float64)
        if tau is not None:
            if tau.shape != (k,) or not (np.isfinite(tau).all() and (tau > 0).all()):
                raise AcquisitionError(f"singular values must be {k} positive numbers, got shape {tau.shape}")
            source.append("variances from the singular values")
    return x0, tau, ", ".join(source)


def _mode_energy(W: np.ndarray, measured, offset: np.ndarray) -> tuple[np.ndarray, float]:
    """Energy of ``measured - offset`` along W's columns and outside them (one pass over column blocks)."""
    energy = np.zeros(W.shape[1])
    total = 0.0
    for cols in column_blocks(*measured.shape):
        b = np.asarray(measured[:, cols], dtype=np.float64) - offset[:, None]
        c = W.T @ b
        energy += np.einsum("ij,ij->i", c, c)
        total += float(np.einsum("ij,ij->", b, b))
    return energy, max(total - float(energy.sum()), 0.0)


def _pinv_sizes(top: int) -> list[int]:
    if top <= 64:
        return list(range(1, top + 1))
    return sorted({int(round(v)) for v in np.geomspace(1, top, 40)} | {top})


def _pinv_risk(A: np.ndarray, kp: int, tau: np.ndarray, c: float, sig2: float) -> float:
    """Expected squared coefficient error of the centred plain solve on the first kp vectors, under the prior.

    With ``x - x0 ~ N(0, c diag(tau^2))`` and white noise of variance sig2 the
    estimate ``x0 + P (b - A x0)`` errs by ``(P A - I)(x - x0) + P e``:
    ``c ||(I - P A) T||_F^2 + sig2 ||P||_F^2``.
    """
    s, k = A.shape
    P = np.zeros((k, s))
    P[:kp] = np.linalg.pinv(A[:, :kp])
    E = np.eye(k) - P @ A
    return float(c * np.sum((E * tau[None, :]) ** 2) + sig2 * np.sum(P**2))


def _positive_noise(noise_var) -> float:
    try:
        alpha = float(noise_var)
    except (TypeError, ValueError):
        raise AcquisitionError(f"noise_var must be a positive number, got {noise_var!r}") from None
    if not np.isfinite(alpha) or alpha <= 0:
        raise AcquisitionError(f"noise variance must be positive, got {noise_var}")
    return alpha


def _solve_operator(
    A: np.ndarray,
    measured: np.ndarray,
    method: str,
    *,
    x0: np.ndarray,
    tau: np.ndarray | None,
    lam,
    noise_var,
    basis_size,
    rcond: float | None,
) -> tuple[np.ndarray, dict]:
    """The k x s matrix P with coefficients X = x0 + P (B~ - A x0), and what was chosen on the way."""
    s, k = A.shape
    info: dict[str, Any] = {"method": method, "s": s, "k": k}
    offset = A @ x0
    if method == "pinv":
        if basis_size is None:
            if noise_var is not None:
                raise AcquisitionError(
                    "noise_var applies to 'map' and to 'pinv' with k='risk', not to 'pinv' on a fixed number of vectors"
                )
            kp = min(s, k)
            info["basis_size_rule"] = "min(s, k)"
        elif basis_size == "risk":
            if tau is None:
                raise AcquisitionError("k='risk' needs a prior: pass a Basis, S= or prior_var=")
            W, sv, _ = np.linalg.svd(A * tau[None, :], full_matrices=False)
            energy, perp = _mode_energy(W, measured, offset)
            grid = sv[0] ** 2 * np.logspace(-12, 2, 169)
            alpha_ev, c = _evidence_alpha(sv, energy, perp, s, measured.shape[1], grid)
            if noise_var is not None:
                alpha = _positive_noise(noise_var)
                info["noise_rule"] = "given"
            else:
                # GCV's lambda in the same whitening (the filter factors l / (s_i^2 + l) are scale-free)
                alpha_gcv = _gcv_lambda(sv, energy, perp, s, grid)
                # Both estimates take whatever the prior does not explain for noise (a held-out material
                # unlike the training set inflates them), and a truncation throws away what was measured:
                # the risk is weighed with the smaller of the two.
                alpha = min(alpha_ev, alpha_gcv)
                info.update(noise_rule="min(evidence, gcv)", alpha_evidence=alpha_ev, alpha_gcv=alpha_gcv)
            risks = {kp: _pinv_risk(A, kp, tau, c, c * alpha) for kp in _pinv_sizes(min(s, k))}
            kp = min(risks, key=risks.get)
            info.update(basis_size_rule="risk", prior_scale=c, alpha=alpha, noise_var=c * alpha)
        else:
            if noise_var is not None:
                raise AcquisitionError(
                    f"noise_var applies to 'map' and to 'pinv' with k='risk', not to 'pinv' with k={basis_size!r}"
                )
            if (
                isinstance(basis_size, bool)
                or not isinstance(basis_size, (int, np.integer))
                or not 1 <= basis_size <= min(s, k)
            ):
                raise AcquisitionError(
                    f"k must be None, 'risk' or an integer in [1, {min(s, k)}] "
                    f"(at most the {s} measured rows and the {k} basis vectors), got {basis_size!r}"
                )
            kp = int(basis_size)
            info["basis_size_rule"] = "given"
        W, sv, Vt = np.linalg.svd(A[:, :kp], full_matrices=False)
        info["basis_size"] = kp
        info["kappa"] = kappa_of(sv, s, kp)
        tol = sv[0] * max(s, kp) * EPS32 if rcond is None else sv[0] * rcond
        if sv[-1] <= tol:
            raise AcquisitionError(
                f"M U ({s} x {kp}) is singular to float32 precision (sigma_min / sigma_max = "
                f"{sv[-1] / sv[0]:.3g} <= {tol / sv[0]:.3g}): the selected rows do not determine the "
                "coefficients; measure other angle pairs, use fewer basis vectors, or a regularised method"
            )
        P = np.zeros((k, s))
        P[:kp] = (Vt.T / sv) @ W.T
        return P, info
    # regularised solves in whitened coordinates y = T^-1 (x - x0): min ||A T y - r||^2 + lambda ||y||^2
    if method == "tikhonov":
        T = np.ones(k) if tau is None else tau / tau.max()
    else:
        if tau is None:
            raise AcquisitionError(
                "the MAP estimate needs prior variances: pass a Basis (its singular values), S= or prior_var="
            )
        T = tau
    Aw = A * T[None, :]
    W, sv, Vt = np.linalg.svd(Aw, full_matrices=False)
    info["kappa"] = kappa_of(np.linalg.svd(A, compute_uv=False), s, k)
    info["basis_size"] = k
    need_energy = (method == "tikhonov" and isinstance(lam, str)) or (method == "map" and noise_var is None)
    if need_energy:
        energy, perp = _mode_energy(W, measured, offset)
        grid = sv[0] ** 2 * np.logspace(-12, 2, 169)
    if method == "tikhonov":
        if isinstance(lam, str):
            if lam == "gcv":
                lam_v = _gcv_lambda(sv, energy, perp, s, grid)
            elif lam == "lcurve":
                lam_v = _lcurve_lambda(sv, energy, perp, grid)
            else:
                raise AcquisitionError(f"lam must be a number, 'gcv' or 'lcurve'; got {lam!r}")
        else:
            try:
                lam_v = float(lam)
            except (TypeError, ValueError):
                raise AcquisitionError(f"lam must be a number, 'gcv' or 'lcurve'; got {lam!r}") from None
            if not np.isfinite(lam_v) or lam_v < 0:
                raise AcquisitionError(f"lambda must be finite and >= 0, got {lam}")
        info["lambda"] = lam_v
        info["lambda_rule"] = lam if isinstance(lam, str) else "given"
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(sv**2 + lam_v > 0, sv / (sv**2 + lam_v), 0.0)
        return (T[:, None] * (Vt.T * f)) @ W.T, info
    # MAP: posterior mean, x = x0 + T A'^T (A' A'^T + alpha)^-1 (b - A x0), A' = A T
    if noise_var is not None:
        alpha = _positive_noise(noise_var)
        info.update(alpha=alpha, noise_var=alpha, prior_rule="given")
    else:
        alpha, c = _evidence_alpha(sv, energy, perp, s, measured.shape[1], grid)
        info.update(alpha=alpha, prior_scale=c, noise_var=c * alpha, prior_rule="evidence")
    f = sv / (sv**2 + alpha)
    return (T[:, None] * (Vt.T * f)) @ W.T, info


def reconstruct(
    U,
    rows,
    measured,
    *,
    method: str = "pinv",
    lam="gcv",
    k=None,
    S=None,
    noise_var=None,
    prior_mean=None,
    prior_var=None,
    rcond: float | None = None,
    out: np.ndarray | None = None,
    sampling: Sampling | None = None,
    channel: str | None = None,
    return_info: bool = False,
    backend: str = "numpy",
    **deprecated,
):
    """The full (n x m) matrix from its measured rows, through a basis.

    Every method estimates the coefficients as the prior mean x0 plus a
    correction from the measured residual ``B~ - M U x0``: with x0 the mean
    coefficients of the training data the estimate falls back to the mean
    material where the measurements say nothing, instead of to zero (which in
    log Y is a black, grey-less material: relative errors near 1).

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
        Orthonormal basis (one channel, e.g. log Y).
    rows : array_like of int, shape (s,)
        The measured angle pairs (distinct).
    measured : ndarray, shape (s, m)
        Their values, row i of ``measured`` for angle pair ``rows[i]``.
    method : {"pinv", "tikhonov", "map"}
        ``pinv``: eq. (1) on the first ``k`` vectors,
        ``x0 + (M U_k')^+ (B~ - M U x0)``; refuses a singular M U_k'.
        ``tikhonov``: ``min ||M U X - B~||^2 + lambda ||T^-1 (X - x0)||^2``,
        T the prior standard deviations scaled to a largest of 1 (the
        identity without a prior): the standard-form Tikhonov of the prior.
        ``map``: posterior mean under ``X ~ N(x0, c T^2)`` and white noise
        ``c alpha``.
    lam : float, "gcv" or "lcurve"
        Tikhonov's lambda, or the rule that picks it: generalised
        cross-validation (default) or the corner of the L-curve.
    k : None, int or "risk"
        ``pinv``: the leading vectors used (``basis_size=`` is its deprecated
        name; the info dict keeps the key ``basis_size``). None: all, or the first s
        when fewer rows than vectors are measured; ``"risk"``: the size of
        least expected error under the prior, its scale set by the marginal
        likelihood and the noise the smaller of the marginal likelihood's
        (as for ``map``) and GCV's (as for ``tikhonov``) estimates, or
        ``noise_var`` where given. Each estimate counts what the prior fails
        to explain as noise (a held-out material unlike the training data
        inflates it) and a truncation discards measured information, so the
        smaller is used: on the psm photographs the marginal likelihood alone
        cut the basis to 3 of 7 vectors for one object.
    S : ndarray, shape (k,), optional
        Singular values, the prior's shape when U is a plain matrix and no
        ``prior_var`` is given.
    noise_var : float, optional
        ``map`` and ``pinv`` with ``k="risk"``: the noise variance
        relative to the prior variances (alpha); default by maximum marginal
        likelihood (``map``) or as said under ``k``. Refused for
        ``pinv`` on a fixed size.
    prior_mean, prior_var : ndarray, shape (k,), optional
        The prior (e.g. :func:`coefficient_prior` of the training data).
        Default: ``U.meta["coefficient_mean"]`` / ``["coefficient_var"]`` of
        a Basis where present, else a zero mean and variances ``S^2``.
    rcond : float, optional
        ``pinv``: relative singular value below which M U counts as singular
        (default ``max(s, k) * eps(float32)``).
    out : ndarray, shape (n, m), optional
        Where to write (e.g. a memmap); written one column block at a time.
    sampling : Sampling, optional
        The data's sampling; must equal the basis' own when U is a Basis.
    channel : str, optional
        The data's channel (e.g. ``"logY"``); refused if the Basis codes another.
    return_info : bool
        Also return a dict of what was chosen (lambda, alpha, kappa, basis size).
    backend : {"numpy", "torch", "torch-cuda", "auto"}
        Where the (n x k) by (k x m) product ``U X`` runs
        (:func:`linbtf.linalg.backends.operand`).

    Returns
    -------
    ndarray, shape (n, m), float32
        (and the info dict when ``return_info``)

    Raises
    ------
    AcquisitionError
        Singular M U for ``pinv``, NaN/Inf measurements, repeated rows, bad
        parameters, a basis of another channel.
    ShapeError
        Shapes that do not fit.
    SamplingError
        A basis from another sampling, rows out of range.
    """
    size = renamed_keyword(deprecated, "basis_size", "k", k, "reconstruct")
    if method not in RECONSTRUCT_METHODS:
        raise AcquisitionError(f"unknown reconstruction method {method!r}; choose one of {RECONSTRUCT_METHODS}")
    check_channel(U, channel, "the measured data")
    U64, S_b, bsamp = basis_parts(U)
    check_sampling(bsamp, sampling, "the measured data")
    n, kb = U64.shape
    rows = check_rows(rows, n)
    measured = check_measured(measured, rows)
    x0, tau, source = _prior(U, kb, S_b if S is None else S, prior_mean, prior_var, method=method, s=rows.size)
    P, info = _solve_operator(
        U64[rows], measured, method, x0=x0, tau=tau, lam=lam, noise_var=noise_var, basis_size=size, rcond=rcond
    )
    info["prior"] = source
    m = measured.shape[1]
    if out is None:
        out = np.empty((n, m), dtype=np.float32)
    elif out.shape != (n, m):
        raise ShapeError(f"out must have shape ({n}, {m}), got {out.shape}")
    U32 = np.asarray(U.U if isinstance(U, Basis) else U, dtype=np.float32)
    P32 = P.astype(np.float32)
    offset = (U64[rows] @ x0).astype(np.float32)
    base = (U64 @ x0).astype(np.float32)
    from ...linalg.backends import operand

    blocks = list(column_blocks(n, m))
    op = operand(U32, backend=backend, l=max(len(range(*c.indices(m))) for c in blocks))
    for cols in blocks:
        r = np.asarray(measured[:, cols], dtype=np.float32) - offset[:, None]
        out[:, cols] = op.right(P32 @ r) + base[:, None]
    return (out, info) if return_info else out


def _same_directions(a: Sampling, b: Sampling) -> bool:
    return a.n == b.n and np.allclose(a.light, b.light, atol=1e-6) and np.allclose(a.view, b.view, atol=1e-6)


def reconstruct_btf(bases: Basis | Mapping[str, Basis], rows, measured: Btf, *, method: str = "pinv", **options) -> Btf:
    """A whole BTF from a BTF of its measured images, channel by channel.

    Parameters
    ----------
    bases : Basis or mapping channel -> Basis
        One basis per channel of the bases' colour model (the paper's: log Y,
        U/Y, V/Y); all on one sampling.
    rows : array_like of int, shape (s,)
        The measured angle pairs of the bases' sampling.
    measured : Btf
        The s measured images; its directions must be those of ``rows``.
    method, **options
        As for :func:`reconstruct` (``lam``, ``noise_var``, ...).

    Returns
    -------
    Btf
        On the bases' sampling, in their colour model.
    """
    if isinstance(bases, Basis):
        bases = {bases.channel: bases}
    bases = dict(bases)
    if not bases:
        raise AcquisitionError("reconstruct_btf needs at least one basis")
    first = next(iter(bases.values()))
    samp, cmodel = first.sampling, first.color_model
    for ch, b in bases.items():
        if b.channel != ch:
            raise AcquisitionError(f"the basis given for channel {ch!r} models channel {b.channel!r}")
        check_sampling(samp, b.sampling, f"the basis of channel {ch!r}")
        if b.color_model != cmodel:
            raise AcquisitionError(f"bases of colour models {cmodel!r} and {b.color_model!r} mixed")
    rows = check_rows(rows, samp.n)
    if measured.n != rows.size:
        raise ShapeError(f"the measured BTF has {measured.n} images for {rows.size} planned rows")
    if not _same_directions(measured.sampling, samp.subset(rows)):
        raise SamplingError(
            f"the measured BTF's directions are not those of the planned rows of the bases' sampling {samp.name!r}"
        )
    data = measured.to_color_model(cmodel) if measured.color_model != "custom" else measured
    missing = [ch for ch in data.channels if ch not in bases]
    if missing:
        raise AcquisitionError(f"no basis for channel(s) {missing}; bases given for {sorted(bases)}")
    out = np.empty((len(data.channels), samp.n, measured.m), dtype=np.float32)
    for i, ch in enumerate(data.channels):
        reconstruct(bases[ch], rows, data.matrix(ch), method=method, out=out[i], channel=ch, **options)
    return Btf(
        out,
        samp,
        measured.shape,
        color_model=data.color_model,
        channels=data.channels,
        name=f"{measured.name}[sparse-{method}]",
        meta={**measured.meta, "sparse_rows": rows.tolist()},
    )
