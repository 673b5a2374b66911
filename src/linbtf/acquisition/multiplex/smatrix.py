"""S-matrices (Harwit and Sloane 1979): the constructions, block patterns for any light count, the inverse.

References
----------
.. [1] M. Harwit, N. J. A. Sloane, *Hadamard Transform Optics*, Academic
   Press 1979 (S-matrices, their inverse, the noise gain).
.. [2] R. G. Stanton, D. A. Sprott, "A family of difference sets", Canadian
   J. Math. 10, 1958 (twin-prime difference sets).
"""

from __future__ import annotations

import numpy as np

from ...errors import AcquisitionError

__all__ = [
    "CONSTRUCTIONS",
    "MAX_ORDER",
    "constructions",
    "s_matrix",
    "s_matrix_orders",
    "is_s_matrix",
    "best_order",
    "block_orders",
    "pattern_matrix",
    "s_inverse",
]

#: The S-matrix constructions, in the order :func:`s_matrix` prefers them when several apply.
CONSTRUCTIONS = ("sylvester", "quadratic-residue", "twin-prime")
#: Largest order built: an (n, n) uint8 matrix of 1 GiB.
MAX_ORDER = 32767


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


def s_matrix(n: int, *, dtype=np.uint8, construction: str | None = None) -> np.ndarray:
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
                f"{n} lights"
            )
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
        M[start : start + n, start : start + n] = s_matrix(n, dtype=dtype)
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
        raise AcquisitionError(
            f"a matrix of shape {S.shape} is not an S-matrix (S S^T != (n+1)/4 (I + J)); "
            "use unmixing_matrix for a general pattern matrix"
        )
    n = S.shape[0]
    return (2.0 / (n + 1)) * (2.0 * S.T.astype(np.float64) - 1.0)
