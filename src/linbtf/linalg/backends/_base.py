"""What every array backend shares: operands, the two pass kernels and their calibration.

A backend reduces every product with the data matrix to one of two kernels
of a C-ordered matrix A (n_A x m_A):

``nn(A, X)``
    ``A @ X``, X of shape (m_A, l). The kernel BLAS libraries tune first.
``tn(A, Y)``
    ``A^T @ Y``, Y of shape (n_A, l). Several ways compute it (a backend's
    ``TN_VARIANTS``: the transposed call, the swapped product
    ``(Y^T A)^T``, a split over the cores); which one is fastest depends on
    the BLAS, the shape and the thread count. A backend asked for by name
    runs its first (default) variant, bit-reproducibly; the calibrated
    instances that ``auto`` uses time every variant on a block of the real
    operands (views, no copy on the CPU) at the first product of each shape
    and keep the fastest for that shape (:func:`calibration` lists what was
    measured).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from ...errors import BackendError, ShapeError
from ..kernels import gram64

__all__ = ["Backend", "Operand", "calibration", "pass_flops"]

#: Side of the block on which the TN variants are timed (a 4,096 x 4,096 block and l columns:
#: 5 GFLOP at l = 153, tens of milliseconds).
CALIBRATION_SIDE = 4096
#: Products smaller than this many times the calibration block use the backend's default variant:
#: measuring would cost more than it can save.
CALIBRATION_MIN_RATIO = 8

# (backend name, dtype, log2 buckets of n_A, m_A, l) -> {"variant": best, "rates": {variant: GFLOP/s}}
_CALIBRATION: dict = {}
_LOCK = threading.Lock()


def pass_flops(n: int, m: int, l: int) -> float:
    """Floating-point operations of one pass, ``(n x m) @ (m x l)``: 2 n m l."""
    return 2.0 * n * m * l


def calibration() -> dict:
    """What the TN calibrations measured so far in this process (a copy).

    Returns
    -------
    dict
        ``{(backend, dtype, bucket_n, bucket_m, bucket_l): {"variant": str, "rates": {variant: GFLOP/s}}}``
    """
    with _LOCK:
        return {k: {"variant": v["variant"], "rates": dict(v["rates"])} for k, v in _CALIBRATION.items()}


def _bucket(x: int) -> int:
    return int(round(math.log2(max(1, x))))


class Backend:
    """One array library on one device; subclasses implement the conversions and kernels.

    Attributes
    ----------
    name : str
        One of :data:`linbtf.linalg.backends.BACKENDS` (never ``auto``).
    device : str
        Where the products run (``cpu``, ``cuda:0``).
    TN_VARIANTS : tuple of str
        The ways :meth:`tn` can run; the first is the default.
    """

    name = "base"
    device = "cpu"
    TN_VARIANTS: tuple[str, ...] = ("direct",)
    #: Whether TN products pick their variant by measurement (``auto``). Off, they always run the
    #: first variant: the same bits on every run, which timing-based choices cannot promise.
    calibrated = False

    # -- to implement ---------------------------------------------------------------------------
    def put(self, A: np.ndarray):
        """The backend's copy (or view) of a C-ordered numpy matrix."""
        raise NotImplementedError

    def to_backend(self, X: np.ndarray):
        """A small numpy operand (X, Y) in the backend."""
        raise NotImplementedError

    def to_numpy(self, Y) -> np.ndarray:
        """A backend result as numpy (a view where the memory is shared)."""
        raise NotImplementedError

    def nn(self, A, X):
        """``A @ X`` in the backend (numpy and torch spell it alike)."""
        return A @ X

    def tn_variant(self, A, Y, variant: str):
        """``A^T @ Y`` in the backend, computed the way ``variant`` names.

        ``direct``: ``A.T @ Y``; ``swapped``: ``(Y.T @ A).T`` (an F-ordered
        result, no copy). Subclasses add their own variants.
        """
        if variant == "direct":
            return A.T @ Y
        if variant == "swapped":
            return (Y.T @ A).T
        raise BackendError(f"{self.name}: unknown A^T Y variant {variant!r}")

    def synchronize(self) -> None:
        """Wait for queued device work (for timing); a no-op on the CPU."""

    # -- the short-side orthonormalisation's products (linbtf.linalg.backends.orth) ----------------
    def short_gram(self, Y: np.ndarray) -> np.ndarray:
        """``Y^T Y`` in float64 of a numpy (r x l) array, as numpy (l x l)."""
        return gram64(Y)

    def short_apply(self, Y: np.ndarray, C: np.ndarray) -> np.ndarray:
        """``Y C`` computed in float64 and rounded once to Y's dtype, as numpy (r x l).

        A row block at a time: the float64 temporaries stay at 32 MiB.
        """
        out = np.empty((Y.shape[0], C.shape[1]), dtype=Y.dtype)
        step = max(1, (1 << 22) // max(1, Y.shape[1]))
        for r0 in range(0, Y.shape[0], step):
            out[r0 : r0 + step] = Y[r0 : r0 + step].astype(np.float64) @ C
        return out

    # -- shared ---------------------------------------------------------------------------------
    def operand(self, B) -> Operand:
        """B held by this backend for repeated products (moved to the device once).

        Parameters
        ----------
        B : ndarray, shape (n, m)
            C- or F-ordered (a transpose view is not copied); any other layout
            is copied once into C order. float32 stays float32, other types
            become float64.
        """
        B = np.asarray(B)
        if B.ndim != 2:
            raise ShapeError(f"a backend operand must be a matrix, got shape {B.shape}")
        if B.dtype not in (np.float32, np.float64):
            B = B.astype(np.float64)
        if B.flags.c_contiguous:
            A, transposed = B, False
        elif B.flags.f_contiguous:
            A, transposed = B.T, True
        else:  # a strided view: one copy, so that the BLAS reads contiguous panels
            A, transposed = np.ascontiguousarray(B), False
        return Operand(self, self.put(A), transposed, B.shape, B.dtype)

    def tn(self, A, Y):
        """``A^T @ Y``: the default variant, or the fastest measured for this shape when calibrated."""
        return self.tn_variant(A, Y, self._best_tn(A, Y) if self.calibrated else self.TN_VARIANTS[0])

    def _best_tn(self, A, Y) -> str:
        if len(self.TN_VARIANTS) == 1:
            return self.TN_VARIANTS[0]
        n_a, m_a = A.shape
        l = Y.shape[1]
        side = CALIBRATION_SIDE
        if pass_flops(n_a, m_a, l) < CALIBRATION_MIN_RATIO * pass_flops(min(n_a, side), min(m_a, side), l):
            return self.TN_VARIANTS[0]
        key = self._key(A.shape, A.dtype, l)
        with _LOCK:
            hit = _CALIBRATION.get(key)
        if hit is not None:
            return hit["variant"]
        h, w = min(n_a, side), min(m_a, side)
        # Views of the real operands: no copy, and the real leading dimension.
        return self.remember_tn(A.shape, A.dtype, l, self.measure_tn(A[:h, :w], Y[:h]))

    def _key(self, shape, dtype, l: int) -> tuple:
        return (
            self.name,
            str(np.dtype(str(dtype).replace("torch.", ""))),
            _bucket(shape[0]),
            _bucket(shape[1]),
            _bucket(l),
        )

    def measure(self, fn, flops: float, repeats: int = 2) -> float:
        """GFLOP/s of ``fn()`` (best of ``repeats``, device work included)."""
        best = math.inf
        for _ in range(repeats):
            self.synchronize()
            t0 = time.perf_counter()
            fn()
            self.synchronize()
            best = min(best, time.perf_counter() - t0)
        return flops / max(best, 1e-9) / 1e9

    def measure_tn(self, Ab, Yb) -> dict:
        """GFLOP/s of every TN variant on the block ``Ab^T @ Yb``, repeats interleaved."""
        flops = pass_flops(Ab.shape[0], Ab.shape[1], Yb.shape[1])
        rates = {v: 0.0 for v in self.TN_VARIANTS}
        for _ in range(2):  # interleaved, the best of each: robust to a shared machine
            for v in self.TN_VARIANTS:
                rates[v] = max(rates[v], self.measure(lambda: self.tn_variant(Ab, Yb, v), flops, repeats=1))  # noqa: B023 - called within this iteration
        return rates

    def remember_tn(self, shape, dtype, l: int, rates: dict) -> str:
        """Keep the fastest TN variant measured for this shape; returns its name."""
        variant = max(rates, key=lambda v: rates[v])
        with _LOCK:
            _CALIBRATION[self._key(shape, dtype, l)] = {"variant": variant, "rates": dict(rates)}
        return variant

    def __repr__(self) -> str:
        return f"<linbtf backend {self.name} on {self.device}>"


class Operand:
    """A matrix B held by a backend: the two products of a pass, numpy in and numpy out.

    Attributes
    ----------
    backend : Backend
    shape : (int, int)
        B's shape (n, m).
    dtype : numpy.dtype
        float32 or float64; operands are cast to it, results have it.
    """

    def __init__(self, backend: Backend, A, transposed: bool, shape, dtype):
        self.backend = backend
        self._A = A  # C-ordered: B itself, or B^T when transposed
        self._transposed = transposed
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)

    @property
    def T(self) -> Operand:
        """B^T, sharing the backend's copy."""
        return Operand(self.backend, self._A, not self._transposed, self.shape[::-1], self.dtype)

    @property
    def nbytes(self) -> int:
        return self.shape[0] * self.shape[1] * self.dtype.itemsize

    def _operand(self, X, rows: int, what: str):
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[0] != rows:
            raise ShapeError(
                f"{what}: expected an operand of shape ({rows}, l) for a {self.shape} matrix, got {X.shape}"
            )
        return self.backend.to_backend(np.ascontiguousarray(X, dtype=self.dtype))

    @property
    def data(self):
        """The backend's C-ordered matrix: B, or B^T when B was F-ordered."""
        return self._A

    def data_as_B(self):
        """B itself in the backend (a transposed view of :attr:`data` where needed)."""
        return self._A.T if self._transposed else self._A

    def right_backend(self, Xb):
        """``B @ X`` for an operand already in the backend; the result stays there."""
        be = self.backend
        return be.tn(self._A, Xb) if self._transposed else be.nn(self._A, Xb)

    def left_backend(self, Qb):
        """``B^T @ Q`` for an operand already in the backend; the result stays there."""
        be = self.backend
        return be.nn(self._A, Qb) if self._transposed else be.tn(self._A, Qb)

    def right(self, X) -> np.ndarray:
        """``B @ X``.

        Parameters
        ----------
        X : array_like, shape (m, l)

        Returns
        -------
        ndarray, shape (n, l)
        """
        return self.backend.to_numpy(self.right_backend(self._operand(X, self.shape[1], "B @ X")))

    def left(self, Q) -> np.ndarray:
        """``B^T @ Q``.

        Parameters
        ----------
        Q : array_like, shape (n, l)

        Returns
        -------
        ndarray, shape (m, l)
        """
        return self.backend.to_numpy(self.left_backend(self._operand(Q, self.shape[0], "B^T @ Q")))

    def __repr__(self) -> str:
        return f"<Operand {self.shape[0]} x {self.shape[1]} {self.dtype} on {self.backend.name}>"


def require(condition: bool, message: str) -> None:
    """Raise :class:`BackendError` with ``message`` unless ``condition``."""
    if not condition:
        raise BackendError(message)
