"""Demultiplexing: ``M I_single = I_multiplexed`` solved in closed form, its noise, its gain.

References
----------
.. [1] N. Ratner, Y. Y. Schechner, "Illumination multiplexing within
   fundamental limits", CVPR 2007 (photon noise).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ...errors import AcquisitionError, ShapeError
from .smatrix import is_s_matrix, s_inverse

__all__ = ["unmixing_matrix", "demultiplex", "demultiplexed_variance", "predicted_gain"]


def as_patterns(M) -> np.ndarray:
    M = np.asarray(M)
    if M.ndim != 2 or M.size == 0:
        raise ShapeError(f"a pattern matrix must be 2-D (patterns x lights), got shape {M.shape}")
    if not (np.issubdtype(M.dtype, np.number) or M.dtype == bool):
        raise ShapeError(f"a pattern matrix must be numeric, got dtype {M.dtype}")
    M = M.astype(np.float64)
    if not np.isfinite(M).all():
        raise AcquisitionError("the pattern matrix holds NaN or Inf")
    if (M < 0).any():
        raise AcquisitionError("the pattern matrix holds negative light intensities")
    return M


def unmixing_matrix(M, *, rcond: float | None = None) -> np.ndarray:
    """The matrix W (n x p) with ``I_single = W I_multiplexed``.

    The closed form :func:`s_inverse` for an S-matrix, a block-wise closed
    form for block-diagonal S-matrices (:func:`pattern_matrix`), otherwise
    the inverse (square M) or the least-squares pseudo-inverse (p > n) from
    the SVD of M.

    Parameters
    ----------
    M : array_like, shape (p, n)
        Non-negative pattern matrix, p >= n (binary or with intensities).
    rcond : float, optional
        Singular values below ``rcond * sigma_max`` count as zero (default
        ``max(p, n) * eps``, NumPy's rank tolerance).

    Raises
    ------
    AcquisitionError
        If M is singular (rank below n): some lights cannot be told apart.
    """
    M = as_patterns(M)
    # Acquisitions demultiplex view after view with one M: build W once per (M, rcond).
    return _unmixing_cached(M.tobytes(), M.shape, rcond)


@lru_cache(maxsize=16)
def _unmixing_cached(key: bytes, shape: tuple[int, int], rcond: float | None) -> np.ndarray:
    W = _unmixing(np.frombuffer(key, dtype=np.float64).reshape(shape), rcond)
    W.flags.writeable = False
    return W


def _unmixing(M: np.ndarray, rcond: float | None) -> np.ndarray:
    p, n = M.shape
    if p < n:
        raise AcquisitionError(f"{p} patterns cannot separate {n} lights (need at least {n})")
    if p == n and is_s_matrix(M):
        return s_inverse(M)
    blocks = _s_blocks(M) if p == n else None
    if blocks is not None:
        W = np.zeros((n, n))
        for a, b in blocks:
            W[a:b, a:b] = s_inverse(M[a:b, a:b])
        return W
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    tol = (max(p, n) * np.finfo(np.float64).eps if rcond is None else rcond) * s[0]
    if s[0] == 0 or s[-1] <= tol:
        rank = int((s > tol).sum())
        raise AcquisitionError(
            f"the {p} x {n} pattern matrix is singular (rank {rank} < {n} lights; "
            f"condition number {s[0] / s[-1] if s[-1] else np.inf:.3g}): some lights "
            "cannot be separated"
        )
    return (Vt.T / s) @ U.T


def _s_blocks(M: np.ndarray) -> list[tuple[int, int]] | None:
    """The diagonal blocks of M if it is block-diagonal with S-matrix blocks, else None."""
    n = M.shape[0]
    lit = M != 0
    idx = np.arange(n)
    # A block [a, b) closes where no row in it lights a column >= b and no column in it is lit below b.
    last_col = np.where(lit.any(axis=1), n - 1 - np.argmax(lit[:, ::-1], axis=1), idx)
    last_row = np.where(lit.any(axis=0), n - 1 - np.argmax(lit[::-1, :], axis=0), idx)
    reach = np.maximum.accumulate(np.maximum(np.maximum(last_col, last_row), idx))
    out, a = [], 0
    for b in range(n):
        if reach[b] == b:  # nothing in rows/columns a..b reaches beyond b
            if not is_s_matrix(M[a : b + 1, a : b + 1]):
                return None
            out.append((a, b + 1))
            a = b + 1
    return out if len(out) > 1 else None


def _as_captures(captured, p: int) -> tuple[np.ndarray, tuple[int, ...]]:
    C = np.asarray(captured)
    if C.ndim < 1 or C.shape[0] != p:
        raise ShapeError(f"captures of shape {C.shape} do not fit {p} patterns (one row per pattern)")
    if not np.issubdtype(C.dtype, np.number):
        raise ShapeError(f"captures must be numeric, got dtype {C.dtype}")
    trailing = C.shape[1:]
    C = C.reshape(p, -1)
    bad = ~np.isfinite(C)
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        raise AcquisitionError(
            f"{int(bad.sum())} captured values are NaN or Inf (in patterns "
            f"{rows[:5].tolist()}{' ...' if rows.size > 5 else ''}); mask or re-take them"
        )
    return C, trailing


def demultiplex(M, captured, *, saturated=None, on_saturated: str = "raise", backend: str = "numpy") -> np.ndarray:
    """Single-light images from multiplexed captures: solve ``M I_single = I_multiplexed`` (4.2).

    Parameters
    ----------
    M : array_like, shape (p, n)
        Pattern matrix (p >= n; see :func:`unmixing_matrix`).
    captured : array_like or Capture, shape (p, ...)
        One row per pattern, any trailing shape (texels, (h, w), colour
        ...). A :class:`~linbtf.acquisition.multiplex.camera.Capture` (any object
        with ``values`` and ``saturated``) brings its own saturation mask.
    saturated : array_like of bool, shape (p, ...), optional
        Clipped measurements. With a dense inverse one clipped capture
        corrupts every light its pattern shares with others at that pixel.
    on_saturated : {"raise", "nan", "ignore"}
        ``"raise"`` (default): an error naming how many values are clipped;
        ``"nan"``: the demultiplexed values a clipped capture touches become
        NaN (mask them downstream); ``"ignore"``: use the clipped values as
        they are (biased low).
    backend : {"numpy", "torch", "torch-cuda", "auto"}
        Where the product ``W C`` runs (:func:`linbtf.linalg.backends.operand`).

    Returns
    -------
    ndarray, shape (n, ...)
        float32 for float32 or integer captures, else float64.

    Raises
    ------
    AcquisitionError
        Singular M, NaN/Inf captures, or saturated captures with
        ``on_saturated="raise"``.
    ShapeError
        Captures with a first axis other than p.
    """
    # A Capture (linbtf.acquisition.multiplex.camera, the layer above) is known by its fields, not imported.
    if hasattr(captured, "values") and hasattr(captured, "saturated") and not isinstance(captured, np.ndarray):
        saturated = captured.saturated if saturated is None else saturated
        captured = captured.values
    W = unmixing_matrix(M)
    n, p = W.shape
    C, trailing = _as_captures(captured, p)
    dtype = np.float64 if C.dtype == np.float64 else np.float32
    from ...linalg.backends import operand

    X = operand(W.astype(dtype), backend=backend, l=C.shape[1]).right(C.astype(dtype, copy=False))
    if saturated is not None:
        if on_saturated not in ("raise", "nan", "ignore"):
            raise AcquisitionError(f"on_saturated must be 'raise', 'nan' or 'ignore', got {on_saturated!r}")
        sat = np.asarray(saturated, dtype=bool)
        if sat.shape != (p,) + trailing:
            raise ShapeError(f"saturation mask of shape {sat.shape} does not fit captures {(p,) + trailing}")
        sat = sat.reshape(p, -1)
        if sat.any():
            if on_saturated == "raise":
                rows = np.flatnonzero(sat.any(axis=1))
                raise AcquisitionError(
                    f"{int(sat.sum())} captured values are saturated (in {rows.size} of {p} patterns, e.g. "
                    f"{rows[:5].tolist()}); shorten the exposure or pass on_saturated='nan' or 'ignore'"
                )
            if on_saturated == "nan":
                touched = (np.abs(W) > 0).astype(np.float32) @ sat.astype(np.float32) > 0
                X[touched] = np.nan
    return X.reshape((n,) + trailing)


def demultiplexed_variance(M, variance) -> np.ndarray:
    """Noise variance of the demultiplexed images, from independent capture noise.

    ``Var(I_single) = (W o W) Var(I_multiplexed)`` with W the unmixing matrix
    and ``o`` the element-wise product (captures are independent).

    Parameters
    ----------
    M : array_like, shape (p, n)
    variance : array_like, shape (p, ...)
        Per-value noise variance of the captures (e.g. :attr:`Capture.variance`).

    Returns
    -------
    ndarray, shape (n, ...)
    """
    W = unmixing_matrix(M)
    V, trailing = _as_captures(variance, W.shape[1])
    if (V < 0).any():
        raise AcquisitionError("a noise variance is negative")
    dtype = np.float64 if V.dtype == np.float64 else np.float32
    return ((W * W).astype(dtype) @ V.astype(dtype, copy=False)).reshape((W.shape[0],) + trailing)


def predicted_gain(n, *, photon_to_read: float | np.ndarray = 0.0):
    """Noise-standard-deviation gain of an S-matrix of order n over single-light captures.

    Same exposure per capture; noise variance ``sigma_r^2 + lambda`` per
    capture with signal-independent part sigma_r^2 and photon part lambda
    (electrons, proportional to the light collected). A single light gives
    lambda_s; a pattern ``(n + 1)/2`` lights, and demultiplexing scales the
    variance by ``4 n / (n + 1)^2`` (the squared row norm of S^-1), so

        gain = (n + 1)/(2 sqrt(n)) sqrt((1 + chi) / (1 + chi (n + 1)/2)),

    with ``chi = lambda_s / sigma_r^2``. chi = 0 gives Harwit and Sloane's
    (n + 1)/(2 sqrt(n)); chi -> infinity gives sqrt((n + 1)/(2 n)) < 1
    (Ratner and Schechner 2007): multiplexing loses where photon noise
    dominates. Setting gain = 1 gives the break-even ``chi* = (n - 1)/(n + 1)``:
    once a single light's photon variance exceeds about the read-noise
    variance, S-matrix multiplexing no longer pays.

    Parameters
    ----------
    n : int or ndarray
    photon_to_read : float or ndarray
        chi, the single-light photon variance over the signal-independent
        variance (read noise plus quantisation).

    Returns
    -------
    float or ndarray
    """
    n = np.asarray(n, dtype=np.float64)
    chi = np.asarray(photon_to_read, dtype=np.float64)
    if (n < 1).any() or (chi < 0).any():
        raise AcquisitionError("predicted_gain needs n >= 1 and photon_to_read >= 0")
    g = (n + 1) / (2 * np.sqrt(n)) * np.sqrt((1 + chi) / (1 + chi * (n + 1) / 2))
    return float(g) if g.ndim == 0 else g
