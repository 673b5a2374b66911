"""Multiplexed illumination: S-matrix patterns, a camera model, demultiplexing, denoising.

den Brok et al. 2015, section 4.2 (DESIGN.md section 2.6). Instead of one
light at a time, the sample is lit by patterns of several lights, the rows of
a binary matrix M (p x n); the images under single lights follow from

    M I_single = I_multiplexed                                    (4.2)

with I_single (n x texels) and I_multiplexed (p x texels). The optimal
binary patterns for signal-independent noise are the S-matrices of Harwit and
Sloane (1979), built here from Hadamard codes of three families:

- ``n = 2^k - 1``: the Sylvester Hadamard matrix of order n + 1, normalised,
  without its first row and column, with +1 -> 0 and -1 -> 1;
- primes ``n = 3 (mod 4)``: the circulant of {0} and the quadratic
  non-residues mod n (the complement of the Paley difference set);
- twin-prime products ``n = p (p + 2)``: the circulant of the complement of
  the Stanton-Sprott twin-prime difference set.

Every one satisfies S S^T = (n + 1)/4 (I + J) and has the closed-form inverse
S^-1 = 2/(n + 1) (2 S^T - J). With capture noise of a fixed standard deviation
sigma, each demultiplexed image has noise sigma 2 sqrt(n)/(n + 1), an
improvement by (n + 1)/(2 sqrt(n)) over single-light captures of the same
exposure; with photon (shot) noise the patterns' brighter images are noisier
and the gain shrinks, below 1 when photon noise dominates (Ratner and
Schechner 2007; :func:`predicted_gain`).

The camera simulator (:class:`Camera`, :func:`acquire`) turns expected
radiance into noisy measurements: Poisson photon noise, a full-well limit,
Gaussian read noise, a black level and quantisation by an ADC, with an
exposure time per capture chosen so that nothing saturates, a fixed time, or
an HDR bracket. Demultiplexed images keep the noise the basis cannot model;
:func:`denoise` removes it by projecting onto a basis (the paper's
B_denoised = U U^T B_demultiplexed) or by our shrinkage of the coefficients
with a per-coefficient signal prior (``"shrink"``, ``"wiener"``).

References
----------
.. [1] M. Harwit, N. J. A. Sloane, *Hadamard Transform Optics*, Academic
   Press 1979 (S-matrices, their inverse, the noise gain).
.. [2] N. Ratner, Y. Y. Schechner, "Illumination multiplexing within
   fundamental limits", CVPR 2007 (photon noise).
.. [3] Y. Y. Schechner, S. K. Nayar, P. N. Belhumeur, "Multiplexing for
   optimal lighting", IEEE PAMI 29(8), 2007.
.. [4] R. G. Stanton, D. A. Sprott, "A family of difference sets", Canadian
   J. Math. 10, 1958 (twin-prime difference sets).
.. [5] D. den Brok, C. Steinhausen, M. B. Hullin, R. Klein, "Multiplexed
   acquisition of bidirectional texture functions for materials", SPIE 9398,
   2015.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import AcquisitionError, ShapeError

__all__ = [
    "CONSTRUCTIONS",
    "constructions",
    "s_matrix",
    "s_matrix_orders",
    "is_s_matrix",
    "best_order",
    "block_orders",
    "pattern_matrix",
    "s_inverse",
    "unmixing_matrix",
    "demultiplex",
    "demultiplexed_variance",
    "predicted_gain",
    "Camera",
    "Capture",
    "auto_exposure",
    "simulate",
    "acquire",
    "DENOISE_METHODS",
    "denoise",
]

#: The S-matrix constructions, in the order :func:`s_matrix` prefers them when several apply.
CONSTRUCTIONS = ("sylvester", "quadratic-residue", "twin-prime")
#: Largest order built: an (n, n) uint8 matrix of 1 GiB.
MAX_ORDER = 32767
#: Methods of :func:`denoise`.
DENOISE_METHODS = ("project", "shrink", "wiener")


# -- S-matrices ---------------------------------------------------------------------------------
def _is_prime(p: int) -> bool:
    if p < 2:
        return False
    if p % 2 == 0:
        return p == 2
    f = 3
    while f * f <= p:
        if p % f == 0:
            return False
        f += 2
    return True


def _check_order(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise AcquisitionError(f"an S-matrix order must be an integer, got {n!r}")
    n = int(n)
    if not 1 <= n <= MAX_ORDER:
        raise AcquisitionError(f"S-matrix order {n} outside [1, {MAX_ORDER}]")
    return n


def constructions(n: int) -> tuple[str, ...]:
    """The constructions of :data:`CONSTRUCTIONS` that give an S-matrix of order ``n`` (maybe none)."""
    n = _check_order(n)
    out = []
    if (n + 1) & n == 0:  # n + 1 a power of two
        out.append("sylvester")
    if n % 4 == 3 and _is_prime(n):
        out.append("quadratic-residue")
    p = int(np.sqrt(n + 1)) - 1  # n = p (p + 2) = (p + 1)^2 - 1
    if p >= 3 and p * (p + 2) == n and _is_prime(p) and _is_prime(p + 2):
        out.append("twin-prime")
    return tuple(out)


def s_matrix_orders(limit: int) -> list[int]:
    """Every order ``1 <= n <= limit`` for which :func:`s_matrix` has a construction."""
    limit = min(int(limit), MAX_ORDER)
    return [n for n in range(1, limit + 1) if constructions(n)]


def _legendre(x: np.ndarray, p: int) -> np.ndarray:
    """Legendre symbol (x / p) for an odd prime p: 0, +1 (quadratic residue) or -1."""
    residues = np.zeros(p, dtype=bool)
    residues[(np.arange(1, p, dtype=np.int64) ** 2) % p] = True
    x = np.asarray(x) % p
    return np.where(x == 0, 0, np.where(residues[x], 1, -1))


def _circulant(row: np.ndarray) -> np.ndarray:
    """The circulant S[i, j] = row[(j - i) mod n]: the translates of a cyclic difference set."""
    n = row.size
    idx = (np.arange(n)[None, :] - np.arange(n)[:, None]) % n
    return row[idx]


def _sylvester(n: int) -> np.ndarray:
    H = np.ones((1, 1), dtype=np.int8)
    while H.shape[0] < n + 1:
        H = np.block([[H, H], [H, -H]])
    # Sylvester's matrix is already normalised (first row and column all +1).
    return H[1:, 1:] == -1


def _quadratic_residue(n: int) -> np.ndarray:
    # {0} and the non-residues: the complement of the Paley (n, (n-1)/2, (n-3)/4) difference set.
    row = _legendre(np.arange(n), n) != 1
    return _circulant(row)


def _twin_prime(n: int) -> np.ndarray:
    p = int(np.sqrt(n + 1)) - 1
    q = p + 2
    t = np.arange(n)
    x, y = t % p, t % q  # Z_n = Z_p x Z_q (Chinese remainder theorem)
    cx, cy = _legendre(x, p), _legendre(y, q)
    # Complement of the Stanton-Sprott set {(x, y): chi(x) chi(y) = 1} u {(x, 0)}.
    row = ((x == 0) & (y != 0)) | ((x != 0) & (y != 0) & (cx * cy == -1))
    return _circulant(row)


def s_matrix(n: int, dtype=np.uint8, *, construction: str | None = None) -> np.ndarray:
    """The binary S-matrix of order ``n``.

    Parameters
    ----------
    n : int
        The order: ``2^k - 1``, a prime ``= 3 (mod 4)`` or a twin-prime
        product ``p (p + 2)``; :func:`s_matrix_orders` lists them and
        :func:`best_order` picks one for a number of lights.
    dtype : numpy dtype
        ``uint8`` (default) or ``bool``; any numeric dtype works.
    construction : str, optional
        One of :data:`CONSTRUCTIONS`; default the first that applies
        (Sylvester, then quadratic residues, then twin primes).

    Returns
    -------
    ndarray, shape (n, n)
        Rows are illumination patterns (1 = light on), columns lights. Each
        row lights ``(n + 1) / 2`` lights and ``S S^T = (n + 1)/4 (I + J)``.

    Raises
    ------
    AcquisitionError
        For an order none of the constructions reaches (the message names the
        nearest orders that exist), or a construction that does not apply.

    Examples
    --------
    >>> s_matrix(3)
    array([[1, 0, 1],
           [0, 1, 1],
           [1, 1, 0]], dtype=uint8)
    """
    n = _check_order(n)
    have = constructions(n)
    if construction is None:
        if not have:
            below = max((k for k in range(n - 1, 0, -1) if constructions(k)), default=None)
            above = next((k for k in range(n + 1, MAX_ORDER + 1) if constructions(k)), None)
            raise AcquisitionError(
                f"no S-matrix of order {n} (orders are 2^k - 1, primes = 3 mod 4 and twin-prime products "
                f"p(p + 2)); the nearest are {below} and {above}: use best_order / pattern_matrix for "
                f"{n} lights")
        construction = have[0]
    elif construction not in CONSTRUCTIONS:
        raise AcquisitionError(f"unknown S-matrix construction {construction!r}; choose from {CONSTRUCTIONS}")
    elif construction not in have:
        raise AcquisitionError(f"the {construction} construction has no order {n}; order {n} has {have or 'none'}")
    S = {"sylvester": _sylvester, "quadratic-residue": _quadratic_residue, "twin-prime": _twin_prime}[construction](n)
    return S.astype(dtype)


def is_s_matrix(M) -> bool:
    """Whether ``M`` is a binary n x n matrix with ``M M^T = (n + 1)/4 (I + J)`` (exactly)."""
    M = np.asarray(M)
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.size == 0 or M.shape[0] % 4 != 3 and M.shape[0] != 1:
        return False
    if not np.isin(M, (0, 1)).all():
        return False
    n = M.shape[0]
    # Integer entries up to n: float64 products are exact far beyond MAX_ORDER.
    Mf = M.astype(np.float64)
    G = Mf @ Mf.T
    want = np.full((n, n), (n + 1) / 4)
    want[np.diag_indices(n)] = (n + 1) / 2
    return bool(np.array_equal(G, want))


def best_order(lights: int) -> int:
    """The largest S-matrix order that fits ``lights`` light sources.

    The remaining ``lights - best_order(lights)`` lights are not lost:
    :func:`pattern_matrix` covers them with further, smaller S-matrix blocks
    (the greedy decomposition of :func:`block_orders`), each block a separate
    group of captures with its own, smaller gain; a block of order 1 is a
    single-light capture. For Dome II's 198 LEDs: 191 (a prime = 3 mod 4)
    and one block of 7.

    Parameters
    ----------
    lights : int
        Light sources (at least 1).

    Returns
    -------
    int
    """
    if isinstance(lights, bool) or not isinstance(lights, (int, np.integer)) or lights < 1:
        raise AcquisitionError(f"the number of lights must be a positive integer, got {lights!r}")
    n = min(int(lights), MAX_ORDER)
    while not constructions(n):  # terminates: 1 is an order
        n -= 1
    return n


def block_orders(lights: int) -> list[int]:
    """Greedy decomposition of ``lights`` into S-matrix orders, largest first (sums to ``lights``)."""
    out, left = [], int(lights)
    while left > 0:
        out.append(best_order(left))
        left -= out[-1]
    if not out:
        raise AcquisitionError(f"the number of lights must be a positive integer, got {lights!r}")
    return out


def pattern_matrix(lights: int, *, remainder: str = "blocks", dtype=np.uint8) -> np.ndarray:
    """Illumination patterns for any number of lights: block-diagonal S-matrices.

    Parameters
    ----------
    lights : int
    remainder : {"blocks", "single"}
        How the lights beyond :func:`best_order` are captured: by further
        S-matrix blocks (:func:`block_orders`, default) or one at a time.
    dtype : numpy dtype

    Returns
    -------
    ndarray, shape (lights, lights)
        Square and invertible: one capture per light, as with single lights.
    """
    if remainder == "blocks":
        orders = block_orders(lights)
    elif remainder == "single":
        first = best_order(lights)
        orders = [first] + [1] * (int(lights) - first)
    else:
        raise AcquisitionError(f"remainder must be 'blocks' or 'single', got {remainder!r}")
    M = np.zeros((int(lights), int(lights)), dtype=dtype)
    start = 0
    for n in orders:
        M[start : start + n, start : start + n] = s_matrix(n, dtype)
        start += n
    return M


def s_inverse(S) -> np.ndarray:
    """The closed-form inverse ``S^-1 = 2/(n + 1) (2 S^T - J)`` of an S-matrix (Harwit and Sloane 1979).

    Parameters
    ----------
    S : array_like, shape (n, n)
        An S-matrix (checked with :func:`is_s_matrix`).

    Returns
    -------
    ndarray, shape (n, n), float64
    """
    S = np.asarray(S)
    if not is_s_matrix(S):
        raise AcquisitionError(f"a matrix of shape {S.shape} is not an S-matrix (S S^T != (n+1)/4 (I + J)); "
                               "use unmixing_matrix for a general pattern matrix")
    n = S.shape[0]
    return (2.0 / (n + 1)) * (2.0 * S.T.astype(np.float64) - 1.0)


# -- demultiplexing -----------------------------------------------------------------------------
def _as_patterns(M) -> np.ndarray:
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
    M = _as_patterns(M)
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
        raise AcquisitionError(f"the {p} x {n} pattern matrix is singular (rank {rank} < {n} lights; "
                               f"condition number {s[0] / s[-1] if s[-1] else np.inf:.3g}): some lights "
                               "cannot be separated")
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
        raise AcquisitionError(f"{int(bad.sum())} captured values are NaN or Inf (in patterns "
                               f"{rows[:5].tolist()}{' ...' if rows.size > 5 else ''}); mask or re-take them")
    return C, trailing


def demultiplex(M, captured, *, saturated=None, on_saturated: str = "raise") -> np.ndarray:
    """Single-light images from multiplexed captures: solve ``M I_single = I_multiplexed`` (4.2).

    Parameters
    ----------
    M : array_like, shape (p, n)
        Pattern matrix (p >= n; see :func:`unmixing_matrix`).
    captured : array_like or Capture, shape (p, ...)
        One row per pattern, any trailing shape (texels, (h, w), colour
        ...). A :class:`Capture` brings its own saturation mask.
    saturated : array_like of bool, shape (p, ...), optional
        Clipped measurements. With a dense inverse one clipped capture
        corrupts every light its pattern shares with others at that pixel.
    on_saturated : {"raise", "nan", "ignore"}
        ``"raise"`` (default): an error naming how many values are clipped;
        ``"nan"``: the demultiplexed values a clipped capture touches become
        NaN (mask them downstream); ``"ignore"``: use the clipped values as
        they are (biased low).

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
    if isinstance(captured, Capture):
        saturated = captured.saturated if saturated is None else saturated
        captured = captured.values
    W = unmixing_matrix(M)
    n, p = W.shape
    C, trailing = _as_captures(captured, p)
    dtype = np.float64 if C.dtype == np.float64 else np.float32
    X = (W.astype(dtype) @ C.astype(dtype, copy=False))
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
                    f"{rows[:5].tolist()}); shorten the exposure or pass on_saturated='nan' or 'ignore'")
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


def predicted_gain(n, photon_to_read: float | np.ndarray = 0.0):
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


# -- the camera ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Camera:
    """A linear camera: photons to electrons to digital numbers.

    Parameters
    ----------
    full_well : float
        Electrons a pixel holds; more saturate it.
    read_noise : float
        Gaussian read noise, electrons rms (signal independent).
    bits : int
        ADC resolution; the gain (electrons per DN) maps the full well to
        the largest code above the black level.
    black_level : int
        Offset in DN added before quantisation, so that read noise around
        zero signal is not clipped (as in real sensors) and estimates stay
        unbiased.
    flux : float
        Electrons per second collected from unit radiance (lens, quantum
        efficiency and light power in one number): an exposure t of radiance
        L gives ``flux * t * L`` electrons on average.
    shot_noise : bool
        Draw photon noise (Poisson); False gives a signal-independent camera
        (for checking the Harwit-Sloane gain).
    """

    full_well: float = 20000.0
    read_noise: float = 10.0
    bits: int = 12
    black_level: int = 64
    flux: float = 1.0e5
    shot_noise: bool = True

    def __post_init__(self):
        if not (np.isfinite(self.full_well) and self.full_well > 0):
            raise AcquisitionError(f"full_well must be positive, got {self.full_well}")
        if not (np.isfinite(self.read_noise) and self.read_noise >= 0):
            raise AcquisitionError(f"read_noise must be >= 0, got {self.read_noise}")
        if not 2 <= int(self.bits) <= 24:
            raise AcquisitionError(f"bits must lie in [2, 24], got {self.bits}")
        if not 0 <= int(self.black_level) < 2 ** int(self.bits) - 1:
            raise AcquisitionError(f"black_level {self.black_level} outside the {self.bits}-bit range")
        if not (np.isfinite(self.flux) and self.flux > 0):
            raise AcquisitionError(f"flux must be positive, got {self.flux}")

    @property
    def max_code(self) -> int:
        return 2 ** int(self.bits) - 1

    @property
    def gain(self) -> float:
        """Electrons per digital number."""
        return self.full_well / (self.max_code - int(self.black_level))

    @property
    def floor_variance(self) -> float:
        """Signal-independent noise variance, electrons^2: read noise plus quantisation (gain^2 / 12)."""
        return self.read_noise**2 + self.gain**2 / 12


@dataclass
class Capture:
    """Simulated measurements, one row per capture.

    Attributes
    ----------
    values : ndarray, shape (p, ...), float32
        Radiance estimates: black-level-corrected DN converted back to
        radiance, ``(DN - black) gain / (flux t)`` (an HDR merge for brackets;
        the mean over frames when several were averaged).
    exposure : ndarray, shape (p,) or (p, E)
        Exposure times, seconds (E per capture for a bracket).
    saturated : ndarray of bool, shape (p, ...)
        Values clipped by the full well or the ADC (for a bracket: clipped in
        every exposure).
    variance : ndarray, shape (p, ...), float32
        Noise variance of ``values`` predicted by the camera model from the
        measured values themselves (what a real pipeline can compute).
    frames : int
        Frames averaged per capture (:func:`acquire`).
    """

    values: np.ndarray
    exposure: np.ndarray
    saturated: np.ndarray
    variance: np.ndarray
    frames: int = 1

    @property
    def time(self) -> float:
        """Total exposure time, seconds, all frames (camera overheads not modelled)."""
        return float(self.frames * np.sum(self.exposure))


def _as_rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise TypeError(f"rng must be a numpy Generator, an int seed or None, got {type(rng).__name__}")


def _as_radiance(radiance) -> np.ndarray:
    L = np.asarray(radiance)
    if L.ndim < 1 or L.size == 0 or not np.issubdtype(L.dtype, np.number):
        raise ShapeError(f"radiance must be a non-empty numeric array (one row per capture), got {L.shape}")
    L = L.astype(np.float32, copy=False)
    if not np.isfinite(L).all():
        raise AcquisitionError("the radiance to capture holds NaN or Inf")
    if (L < 0).any():
        raise AcquisitionError("the radiance to capture is negative somewhere")
    return L


def auto_exposure(camera: Camera, radiance, *, margin: float = 0.9, max_exposure: float = np.inf) -> np.ndarray:
    """The exposure per capture that fills ``margin`` of the full well at its brightest pixel.

    As if metered from a preview of each pattern: the expected brightest
    pixel collects ``margin * full_well`` electrons, so only noise can push
    a pixel into saturation (for margin 0.9 and a 20,000-electron well the
    headroom is 2,000 electrons, about 15 standard deviations of the photon
    noise at 18,000: practically never).

    Parameters
    ----------
    camera : Camera
    radiance : array_like, shape (p, ...)
        Expected radiance of each capture.
    margin : float
        Fraction of the full well, in (0, 1].
    max_exposure : float
        Longest exposure allowed, seconds (caps all-dark captures).

    Returns
    -------
    ndarray, shape (p,)
    """
    if not 0 < margin <= 1:
        raise AcquisitionError(f"margin must lie in (0, 1], got {margin}")
    L = _as_radiance(radiance)
    peak = L.reshape(L.shape[0], -1).max(axis=1).astype(np.float64)
    with np.errstate(divide="ignore"):
        t = np.minimum(margin * camera.full_well / (camera.flux * peak), max_exposure)
    if not np.isfinite(t).all():
        dark = np.flatnonzero(~np.isfinite(t))
        raise AcquisitionError(f"captures {dark[:5].tolist()} are entirely dark: no exposure fills the well; "
                               "pass max_exposure")
    return t


def _expose(camera: Camera, L: np.ndarray, t: np.ndarray, gen: np.random.Generator):
    """One exposure of each row: (electron estimate, clipped mask)."""
    shape = (L.shape[0],) + (1,) * (L.ndim - 1)
    lam = (camera.flux * t).reshape(shape) * L.astype(np.float64)
    e = gen.poisson(lam).astype(np.float32) if camera.shot_noise else lam.astype(np.float32)
    clipped = e >= camera.full_well
    np.minimum(e, np.float32(camera.full_well), out=e)
    if camera.read_noise:
        e += np.float32(camera.read_noise) * gen.standard_normal(e.shape, dtype=np.float32)
    dn = np.rint(e / np.float32(camera.gain) + np.float32(camera.black_level))
    clipped |= dn >= camera.max_code
    np.clip(dn, 0, camera.max_code, out=dn)
    return (dn - np.float32(camera.black_level)) * np.float32(camera.gain), clipped


def simulate(camera: Camera, radiance, exposure, rng=None) -> Capture:
    """Capture expected radiance with a camera: one exposure, or an HDR bracket, per row.

    Parameters
    ----------
    camera : Camera
    radiance : array_like, shape (p, ...)
        Expected radiance of each capture (>= 0, finite).
    exposure : float or array_like, shape (p,) or (p, E)
        Seconds; a scalar applies to every capture. A 2-D array (p, E) is an
        HDR bracket per capture: E exposures each, merged per pixel as the
        electrons of the unclipped exposures over their summed time (the
        maximum-likelihood estimate under photon noise).
    rng : numpy.random.Generator, int or None

    Returns
    -------
    Capture
    """
    gen = _as_rng(rng)
    L = _as_radiance(radiance)
    p = L.shape[0]
    t = np.asarray(exposure, dtype=np.float64)
    if t.ndim == 0:
        t = np.full(p, float(t))
    if t.shape[0] != p or t.ndim > 2:
        raise ShapeError(f"exposure of shape {t.shape} does not fit {p} captures ((p,) or (p, E))")
    if not (np.isfinite(t).all() and (t > 0).all()):
        raise AcquisitionError("exposure times must be positive and finite")
    if t.ndim == 1:
        e, clipped = _expose(camera, L, t, gen)
        scale = (camera.flux * t).reshape((p,) + (1,) * (L.ndim - 1)).astype(np.float32)
        values = e / scale
        variance = (np.float32(camera.floor_variance) + np.maximum(e, 0)) / scale**2
        return Capture(values, t, clipped, variance)
    # HDR bracket: sum electrons and time over the exposures that did not clip.
    num = np.zeros(L.shape, np.float32)
    den = np.zeros(L.shape, np.float32)
    count = np.zeros(L.shape, np.float32)
    shape = (p,) + (1,) * (L.ndim - 1)
    for j in range(t.shape[1]):
        e, clipped = _expose(camera, L, t[:, j], gen)
        ok = ~clipped
        num += np.where(ok, e, 0)
        den += np.where(ok, (camera.flux * t[:, j]).reshape(shape).astype(np.float32), 0)
        count += ok
    saturated = count == 0
    # All clipped: report the shortest exposure's clipped value (flagged).
    safe = np.where(saturated, np.float32(camera.flux * t.min()), den)
    values = np.where(saturated, camera.full_well / safe, num / safe)
    variance = (count * np.float32(camera.floor_variance) + np.maximum(num, 0)) / safe**2
    return Capture(values.astype(np.float32), t, saturated, variance.astype(np.float32))


def acquire(camera: Camera, I_single, M=None, *, exposure="auto", bracket=None, scale: float = 1.0,
            frames: int = 1, margin: float = 0.9, rng=None) -> Capture:
    """Simulate an acquisition: single-light captures (M = None) or multiplexed ones (``M @ I_single``).

    Parameters
    ----------
    camera : Camera
    I_single : array_like, shape (n, ...)
        Expected image under each single light (radiance, >= 0).
    M : array_like, shape (p, n), optional
        Pattern matrix; None captures the lights one at a time.
    exposure : "auto", float or array_like of shape (p,)
        ``"auto"``: per capture, :func:`auto_exposure` (nothing saturates);
        otherwise fixed times, seconds.
    bracket : sequence of float, optional
        An HDR bracket used for every capture instead (as a light dome takes
        it): each capture is taken at all these times and merged
        (:func:`simulate`); ``exposure`` is then ignored.
    scale : float
        Factor on the exposures (below 1: under-exposed, faster, noisier):
        the knob of the time-against-error trade-off.
    frames : int
        Frames taken and averaged per capture: the way to spend more time
        than one full exposure without saturating (noise variance / frames,
        time x frames).
    margin : float
        Full-well fraction for ``"auto"``.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    Capture
        One row per capture; ``time`` the total exposure.
    """
    L = _as_radiance(I_single)
    if M is not None:
        Mf = _as_patterns(M)
        if Mf.shape[1] != L.shape[0]:
            raise ShapeError(f"pattern matrix of shape {Mf.shape} does not fit {L.shape[0]} single-light images")
        L = (Mf.astype(np.float32) @ L.reshape(L.shape[0], -1)).reshape((Mf.shape[0],) + L.shape[1:])
    p = L.shape[0]
    if not (np.isfinite(scale) and scale > 0):
        raise AcquisitionError(f"scale must be positive, got {scale}")
    if bracket is not None:
        b = np.asarray(bracket, dtype=np.float64).reshape(-1)
        t = np.broadcast_to(b, (p, b.size))
    elif isinstance(exposure, str):
        if exposure != "auto":
            raise AcquisitionError(f"exposure must be 'auto' or times in seconds, got {exposure!r}")
        t = auto_exposure(camera, L, margin=margin)
    else:
        t = exposure
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise AcquisitionError(f"frames must be a positive integer, got {frames!r}")
    t = np.asarray(t, dtype=np.float64) * scale
    gen = _as_rng(rng)
    cap = simulate(camera, L, t, gen)
    if frames == 1:
        return cap
    values, variance, saturated = cap.values.astype(np.float64), cap.variance.astype(np.float64), cap.saturated
    for _ in range(frames - 1):
        nxt = simulate(camera, L, t, gen)
        values += nxt.values
        variance += nxt.variance
        saturated = saturated | nxt.saturated
    # Mean of independent frames: variance of the mean = mean variance / frames.
    return Capture((values / frames).astype(np.float32), cap.exposure, saturated,
                   (variance / frames**2).astype(np.float32), int(frames))


# -- denoising ----------------------------------------------------------------------------------
def _as_basis(U, S):
    from ..basis import Basis

    if isinstance(U, Basis):
        S = U.S if S is None else S
        U = U.U
    U = np.asarray(U)
    if U.ndim != 2 or U.shape[1] > U.shape[0]:
        raise ShapeError(f"a basis must be (n, k) with k <= n, got {U.shape}")
    return U, S


def _column_noise(noise_var, n: int, m: int, trailing) -> np.ndarray | None:
    """Noise variance per column (mean over rows): shape (m,)."""
    if noise_var is None:
        return None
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


def denoise(U, B, method: str = "project", *, S=None, noise_var=None) -> np.ndarray:
    """Remove demultiplexing noise with a basis.

    Parameters
    ----------
    U : ndarray, shape (n, k), or Basis
        Orthonormal basis (e.g. trained on other materials); a
        :class:`~linbtf.basis.Basis` brings its singular values S.
    B : ndarray, shape (n, ...)
        Demultiplexed data, one row per angle pair, any trailing shape.
    method : {"project", "shrink", "wiener"}
        - ``"project"``: the paper's ``U (U^T B)``: noise outside span U is
          removed, noise inside is kept whole, however weak the signal along
          a basis vector;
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
    noise_var : float or ndarray, optional
        Noise variance of B: a scalar, per column (m,) or per value
        (n, ...) (averaged over rows: the shrinkage treats noise as white
        along the basis), e.g. :func:`demultiplexed_variance`. Default:
        estimated from the residual outside span U, ``||B - U X||^2 /
        ((n - k) m)``, which also counts the data's own misfit to the basis
        (an over-estimate: more shrinkage).

    Returns
    -------
    ndarray, shape like B, float32

    Raises
    ------
    AcquisitionError
        NaN/Inf in B (e.g. demultiplexed with ``on_saturated="nan"``: mask
        those columns first), or a noise estimate that needs k < n.
    """
    if method not in DENOISE_METHODS:
        raise AcquisitionError(f"unknown denoising method {method!r}; choose from {DENOISE_METHODS}")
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
    if method == "project":
        return (U @ X).reshape(B.shape)
    m = B2.shape[1]
    sigma2 = _column_noise(noise_var, n, m, trailing)
    if sigma2 is None:
        if k >= n:
            raise AcquisitionError("cannot estimate the noise from a basis that spans everything; pass noise_var")
        resid = float(np.sum(B2.astype(np.float64) ** 2) - np.sum(X.astype(np.float64) ** 2))
        sigma2 = np.full(m, max(resid, 0.0) / ((n - k) * m))
    power = np.mean(X.astype(np.float64) ** 2, axis=1) - sigma2.mean()  # (k,)
    if method == "shrink":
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
    return (U @ (X * factor)).reshape(B.shape)
