"""Baselines without a basis: the nearest measured image, PTM and hemispherical harmonics.

What a user without a basis does: copy each missing image from the nearest
measured angle pair (:func:`nearest_fill`), or, for one-view data such as
RTI captures, fit a low-order function of the light direction to each
pixel's measured values and evaluate it at every light. The two fits RTI
users compare against:

- PTM, the biquadratic polynomial texture map of Malzbender et al. 2001:
  ``L(l_u, l_v) = a0 l_u^2 + a1 l_v^2 + a2 l_u l_v + a3 l_u + a4 l_v + a5``
  with (l_u, l_v) the light direction's components in the sample plane;
- hemispherical harmonics (Gautron et al. 2004) of order 2 (4 functions)
  and 3 (9 functions): the spherical harmonics' construction over the
  hemisphere, ``P_l^|m|(2 cos theta - 1)`` times ``cos(m phi)``
  (m > 0), 1 (m = 0) or ``sin(|m| phi)`` (m < 0), for l < order.

The fits are least squares per pixel over the measured lights, in whatever
channel the values are (linbtf compares in log Y); they need at least as many
measured lights as coefficients.

References
----------
.. [1] T. Malzbender, D. Gelb, H. Wolters, "Polynomial texture maps",
   SIGGRAPH 2001.
.. [2] P. Gautron, J. Krivanek, S. Pattanaik, K. Bouatouch, "A novel
   hemispherical basis for accurate and efficient rendering", EGSR 2004.
"""

from __future__ import annotations

import numpy as np

from ...btf import Btf
from ...errors import AcquisitionError, SamplingError
from ...sampling import Sampling
from ..checks import check_measured, check_rows

__all__ = [
    "nearest_fill",
    "ptm_basis",
    "hsh_basis",
    "light_fit_operator",
    "ptm_fill",
    "hsh_fill",
    "fill_btf",
    "BASELINES",
]

#: The baselines of :func:`fill_btf` and their coefficient counts (None: any number of measured images).
BASELINES = {"naive": None, "ptm": 6, "hsh2": 4, "hsh3": 9}


def nearest_fill(sampling: Sampling, rows, measured) -> np.ndarray:
    """Every image copied from the nearest measured angle pair (the naive baseline).

    Distance between pairs: the sum of squared chord lengths of both
    directions, as :meth:`Sampling.nearest`.

    Parameters
    ----------
    sampling : Sampling
        The full sampling (n pairs).
    rows : array_like of int, shape (s,)
    measured : ndarray, shape (s, m) or (C, s, m)

    Returns
    -------
    ndarray, shape (n, m) or (C, n, m)
    """
    rows = check_rows(rows, sampling.n)
    measured = np.asarray(measured)
    flat = measured if measured.ndim == 2 else measured.reshape(-1, *measured.shape[-2:])[0]
    check_measured(flat, rows)
    if measured.ndim == 3:
        for c in range(1, measured.shape[0]):
            check_measured(measured[c], rows)
    L, V = sampling.light[rows], sampling.view[rows]
    source = np.empty(sampling.n, dtype=np.int64)
    step = max(1, (1 << 22) // rows.size)
    for r0 in range(0, sampling.n, step):
        sl = slice(r0, min(sampling.n, r0 + step))
        d = ((sampling.light[sl, None, :] - L[None]) ** 2).sum(-1) + ((sampling.view[sl, None, :] - V[None]) ** 2).sum(
            -1
        )
        source[sl] = np.argmin(d, axis=1)
    return measured[..., source, :]


def _single_view_lights(sampling: Sampling, what: str) -> np.ndarray:
    """The light directions of a one-view sampling; refuse several views (the fits are per view)."""
    view = np.round(sampling.view, 9)
    if not (view == view[:1]).all():
        raise SamplingError(
            f"{what} fits a function of the light direction for one camera position; the "
            f"sampling {sampling.name!r} has several view directions"
        )
    return np.asarray(sampling.light, dtype=np.float64)


def ptm_basis(light) -> np.ndarray:
    """The 6 biquadratic PTM functions (Malzbender et al. 2001) at unit light directions.

    Parameters
    ----------
    light : ndarray, shape (d, 3)

    Returns
    -------
    ndarray, shape (d, 6)
        ``l_u^2, l_v^2, l_u l_v, l_u, l_v, 1``.
    """
    L = np.asarray(light, dtype=np.float64)
    u, v = L[:, 0], L[:, 1]
    return np.stack([u * u, v * v, u * v, u, v, np.ones_like(u)], axis=1)


def hsh_basis(light, order: int) -> np.ndarray:
    """Hemispherical harmonics (Gautron et al. 2004) of ``order`` (``order**2`` functions) at light directions.

    Parameters
    ----------
    light : ndarray, shape (d, 3)
        Unit directions, z the sample normal (z >= 0 on the hemisphere).
    order : int
        Degrees l = 0 .. order - 1.

    Returns
    -------
    ndarray, shape (d, order**2)
        Normalised so that each function has unit integral of its square over the
        hemisphere (the normalisation does not change a least-squares fit).
    """
    from math import factorial

    from scipy.special import lpmv

    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise AcquisitionError(f"the HSH order must be a positive integer, got {order!r}")
    L = np.asarray(light, dtype=np.float64)
    theta = np.arccos(np.clip(L[:, 2], -1.0, 1.0))
    phi = np.arctan2(L[:, 1], L[:, 0])
    x = 2.0 * np.cos(theta) - 1.0  # the shifted argument maps the hemisphere onto [-1, 1]
    cols = []
    for l in range(int(order)):
        for m in range(-l, l + 1):
            a = abs(m)
            norm = np.sqrt((2 * l + 1) * factorial(l - a) / (2 * np.pi * factorial(l + a)))
            if m:
                norm *= np.sqrt(2.0)
            ang = np.cos(m * phi) if m > 0 else (np.sin(a * phi) if m < 0 else 1.0)
            cols.append(norm * lpmv(a, l, x) * ang)
    return np.stack(cols, axis=1)


def light_fit_operator(A, name: str, *, ridge: float = 0.0) -> np.ndarray:
    """The per-pixel least-squares fit of a function of the light: ``pinv(A)``, shape (c, s).

    The one home of the PTM / HSH fits (:func:`ptm_fill`, :func:`hsh_fill`, ``linbtf evaluate``'s
    baselines and the ``.ptm`` / ``.rti`` writers): the coefficients of every pixel are
    ``pinv(A) @ values`` for the values (s, m) at the s lights whose functions are the rows of ``A``.

    Parameters
    ----------
    A : ndarray, shape (s, c)
        The c functions at the s measured lights.
    name : str
        The fit's name, for the error.
    ridge : float
        With ``ridge > 0``, ridge regression instead,
        ``(A^T A + ridge t I)^{-1} A^T`` with ``t`` the mean diagonal of ``A^T A`` (so the weight is
        relative to the functions' scale): smaller coefficients where ``A`` is ill-conditioned (HSH
        of order 3 on 12 lights: condition number 2,400), which the ``.rti`` writer needs for 8-bit
        coefficients.

    Raises
    ------
    AcquisitionError
        Fewer lights than coefficients, or lights that do not determine them.
    """
    A = np.asarray(A, dtype=np.float64)
    s, c = A.shape
    if s < c:
        raise AcquisitionError(f"{name} has {c} coefficients per pixel: it needs at least {c} measured lights, got {s}")
    if np.linalg.matrix_rank(A) < c:
        raise AcquisitionError(
            f"the {s} measured lights do not determine the {c} {name} coefficients "
            "(their design matrix is singular): measure other lights"
        )
    if not (np.isfinite(ridge) and ridge >= 0):
        raise AcquisitionError(f"ridge must be a number >= 0, got {ridge!r}")
    if ridge == 0:
        return np.linalg.pinv(A)
    G = A.T @ A
    return np.linalg.solve(G + ridge * (np.trace(G) / c) * np.eye(c), A.T)


def _fit_fill(F: np.ndarray, rows: np.ndarray, measured: np.ndarray, name: str) -> np.ndarray:
    s = rows.size
    P = light_fit_operator(F[rows], name)  # (c, s)
    flat = measured.reshape(-1, s, measured.shape[-1])
    out = np.empty(flat.shape[:1] + (F.shape[0], flat.shape[-1]), dtype=np.float32)
    for i, Bm in enumerate(flat):
        out[i] = F @ (P @ Bm.astype(np.float64))
    return out.reshape(measured.shape[:-2] + out.shape[1:])


def _check_many(measured, rows) -> np.ndarray:
    measured = np.asarray(measured)
    if measured.ndim not in (2, 3):
        raise AcquisitionError(f"measured values must have shape (s, m) or (C, s, m), got {measured.shape}")
    for plane in measured.reshape(-1, *measured.shape[-2:]):
        check_measured(plane, rows)
    return measured


def ptm_fill(sampling: Sampling, rows, measured) -> np.ndarray:
    """Every light of a one-view sampling from a per-pixel PTM fitted to the measured lights.

    Parameters
    ----------
    sampling : Sampling
        One view, n lights.
    rows : array_like of int, shape (s,), s >= 6
    measured : ndarray, shape (s, m) or (C, s, m)

    Returns
    -------
    ndarray, shape (n, m) or (C, n, m), float32

    Raises
    ------
    SamplingError
        A sampling with several views.
    AcquisitionError
        Fewer than 6 lights, or lights that do not determine the fit.
    """
    light = _single_view_lights(sampling, "PTM")
    rows = check_rows(rows, sampling.n)
    return _fit_fill(ptm_basis(light), rows, _check_many(measured, rows), "PTM")


def hsh_fill(sampling: Sampling, rows, measured, *, order: int = 3) -> np.ndarray:
    """Every light of a one-view sampling from per-pixel hemispherical harmonics of ``order``.

    As :func:`ptm_fill`, with ``order**2`` coefficients (order 2: 4, order 3: 9).
    """
    light = _single_view_lights(sampling, f"HSH order {order}")
    rows = check_rows(rows, sampling.n)
    return _fit_fill(hsh_basis(light, order), rows, _check_many(measured, rows), f"HSH order {order}")


def fill_btf(measured: Btf, sampling: Sampling, rows, *, method: str = "naive") -> Btf:
    """A whole BTF from a BTF of its measured images by a baseline of :data:`BASELINES`.

    Parameters
    ----------
    measured : Btf
        The s measured images (any colour model: the baseline acts on its channels).
    sampling : Sampling
        The full sampling the rows index.
    rows : array_like of int, shape (s,)
    method : {"naive", "ptm", "hsh2", "hsh3"}

    Returns
    -------
    Btf
        On ``sampling``, in the measured BTF's colour model and channels.
    """
    if method not in BASELINES:
        raise AcquisitionError(f"unknown baseline {method!r}; choose one of {tuple(BASELINES)}")
    rows = check_rows(rows, sampling.n)
    if measured.n != rows.size:
        raise AcquisitionError(f"the measured BTF has {measured.n} images for {rows.size} rows")
    if method == "naive":
        data = nearest_fill(sampling, rows, measured.data)
    elif method == "ptm":
        data = ptm_fill(sampling, rows, measured.data)
    else:
        data = hsh_fill(sampling, rows, measured.data, order=int(method[-1]))
    return Btf(
        data,
        sampling,
        measured.shape,
        channels=measured.channels,
        color_model=measured.color_model,
        name=f"{measured.name}[sparse-{method}]",
        meta={**measured.meta, "sparse_rows": rows.tolist()},
    )
