"""The pass interface: what the SVD algorithms see of the data, and the in-memory provider.

Every algorithm of :mod:`linbtf.linalg.algorithms` sees the matrix only
through a *provider* of passes over a matrix A (r x M, r <= M: providers
present a tall matrix as its transpose). The algorithms hold the short-side
arrays (r x l) and the small l x l matrices as NumPy arrays; every long-side
array (M x l: the sketch, B^T Q, the right factor) belongs to the provider
and is only ever touched through it, as an opaque *long array*. That is what
lets the long side live in memory, in a scratch file on disk or on the
workers of a dask cluster.

A provider implements :class:`Passes`:

========================  ==================================================  ===========
method                    computes                                            passes
========================  ==================================================  ===========
``sketch(l, seed)``       ``A Omega`` (Omega Gaussian, drawn by               1
                          :func:`~linbtf.linalg.kernels.sketch_rows`)
                          and ``||A||^2``
``rmatmul(Q)``            long array ``Z = A^T Q`` and ``Z^T Z``              1
``matmul(Z)``             ``A Z`` for a long array Z                          1
``gram_matrix()``         ``A A^T`` (float64 block sums) and ``||A||^2``      1
``gram(Z)``               ``Z^T Z`` (float64)                                 0
``apply(Z, C)``           ``Z C`` (Z is consumed)                             0
``qr(Z)``                 Householder ``Z = P R`` (TSQR over blocks)          0
``to_array(Z)``           Z as an (M, k) NumPy array                          0
``norm2()``               ``||A||^2`` (float64 sums)                          0 or 1
``stream(step, l)``       a long array whose rows a:b are                     1
                          ``step(a, b, A[:, a:b])``, the column blocks
                          in order (on a grid of
                          :data:`~linbtf.linalg.kernels.UPDATE_COLUMNS`)
``apply_rows(Z, parts)``  rows a:b of Z times C, per ``(a, b, C)``            0
========================  ==================================================  ===========

(``stream`` and ``apply_rows`` only the one-pass method needs: its per-block
step, written once in :mod:`linbtf.linalg.algorithms`, is the algorithm; the
provider only reads the blocks once, in order, and keeps the rows.)

(``norm2`` only EM-PCA needs: in memory it reads the array, out of core it is
a pass) and the attributes ``shape`` (r, M), ``dtype``, ``transposed`` (whether A is
the transpose of the caller's matrix) and ``info`` (an
:class:`~linbtf.linalg.svd.SvdInfo` whose ``passes``, ``gemm_seconds`` and
``gemm_flops`` it updates).

Adding a backend (a GPU array library, a remote store) is writing one class
with these methods; no algorithm changes. Optionally a provider also
offers ``orthonormalize_short(Y, *, values=False) -> (Q, R[, s])`` for the
short-side (r x l) arrays the algorithms hold (``values``: also Y's singular
values, which a Gram-based QR has for free; default
:func:`linbtf.linalg.kernels.orthonormalize`, Householder in NumPy), so that
a backend can run that QR where it is fastest; it returns NumPy arrays, as
``sketch`` and ``matmul`` do (the small l x l steps stay in NumPy). Providers here:
:class:`ArrayPasses` (NumPy, in memory),
:class:`linbtf.scale.blocks.BlockPasses` (column blocks of a store, a lazy
``.btf`` or a memory map, within a memory budget, with prefetch and
checkpoints), :class:`linbtf.scale.distributed.DaskPasses` (a dask array on a
cluster). An array backend such as torch would subclass :class:`ArrayPasses`
and replace its products (``_mm``) and the dense kernels it calls.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import ShapeError
from .kernels import fast_norm2, gram64, gram_rows, orthonormalize, sketch_rows

__all__ = ["Passes", "ArrayPasses", "MaskedArrayPasses", "apply_inplace", "apply_parts", "stream_width"]


@runtime_checkable
class Passes(Protocol):
    """What a data provider offers the SVD algorithms (see the module notes)."""

    shape: tuple[int, int]
    dtype: np.dtype
    transposed: bool
    info: Any

    def sketch(self, l: int, seed: int) -> tuple[np.ndarray, float]:
        """``(A Omega, ||A||^2)``: (r, l) array and float, one pass."""

    def rmatmul(self, Q: np.ndarray) -> tuple[Any, np.ndarray]:
        """``(Z, Z^T Z)`` with Z = A^T Q a long array and the float64 (l, l) Gram, one pass."""

    def matmul(self, Z) -> np.ndarray:
        """``A Z``, (r, l), for a long array Z; one pass."""

    def gram_matrix(self) -> tuple[np.ndarray, float]:
        """``(A A^T, ||A||^2)`` in float64, one pass."""

    def gram(self, Z) -> np.ndarray:
        """``Z^T Z`` in float64, no pass over A."""

    def apply(self, Z, C: np.ndarray):
        """The long array ``Z C`` (Z may not be used again), no pass."""

    def qr(self, Z) -> tuple[Any, np.ndarray]:
        """Householder ``Z = P R``: long array P, float64 R; Z may not be used again."""

    def to_array(self, Z) -> np.ndarray:
        """Z as an (M, k) array of the provider's dtype."""

    def norm2(self) -> float:
        """``||A||^2``."""

    def stream(self, step, l: int):
        """One pass: the long array (M, l) whose rows a:b are ``step(a, b, A[:, a:b])``, blocks in order."""

    def apply_rows(self, Z, parts):
        """The long array whose rows a:b are ``Z[a:b] @ C`` for each ``(a, b, C)`` of ``parts``; no pass."""


def stream_width(r: int, l: int) -> int:
    """Columns of an in-memory block of :meth:`Passes.stream`: a multiple of the update grid, ~16 M entries."""
    from .kernels import BLOCK_ENTRIES, UPDATE_COLUMNS

    return max(1, BLOCK_ENTRIES // max(1, r) // UPDATE_COLUMNS) * UPDATE_COLUMNS


def apply_parts(rows: np.ndarray, a: int, b: int, parts) -> np.ndarray:
    """Rows a:b of a long array (``rows``) times the C of every part ``(a0, b0, C)`` they overlap."""
    out = None
    for a0, b0, C in parts:
        lo, hi = max(a, a0), min(b, b0)
        if lo >= hi:
            continue
        piece = rows[lo - a : hi - a] @ np.asarray(C, dtype=rows.dtype)
        if out is None:
            out = np.empty((b - a, piece.shape[1]), dtype=rows.dtype)
        out[lo - a : hi - a] = piece
    if out is None:
        raise ShapeError(f"internal error: no part covers rows {a}:{b}")
    return out


class ArrayPasses:
    """The in-memory provider: a NumPy matrix (float32 or float64), its long arrays NumPy too.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        Never copied or modified; a tall B is presented as ``B.T`` (a view).
    info : SvdInfo
        Accounting of passes, GEMM time and flops.
    transpose : bool
        Present a tall B as its transpose (default). The one-pass method
        streams B's own columns whatever the shape (the column blocks a store
        holds), so that every provider gives the same factors.

    Notes
    -----
    ``A^T Q`` is computed as ``(Q^T A)^T``, which reads a C-ordered A row by
    row once; long arrays come out Fortran-ordered and are overwritten in
    place by :meth:`apply` (no second M x l array: the memory peak stays
    near the input's size).
    """

    def __init__(self, B: np.ndarray, info, *, transpose: bool = True):
        self.transposed = transpose and B.shape[0] > B.shape[1]
        self.A = B.T if self.transposed else B
        self.shape = self.A.shape
        self.dtype = self.A.dtype
        self.info = info

    # -- accounting ------------------------------------------------------------------------------
    def _timed(self, fn, cols: int):
        t0 = time.perf_counter()
        out = fn()
        self.info.gemm_seconds += time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * self.shape[0] * self.shape[1] * cols
        self.info.passes += 1
        return out

    def _mm(self, X: np.ndarray) -> np.ndarray:
        return self.A @ X

    def _rmm(self, Q: np.ndarray) -> np.ndarray:
        return (Q.T @ self.A).T

    # -- passes ----------------------------------------------------------------------------------
    def sketch(self, l: int, seed: int) -> tuple[np.ndarray, float]:
        omega = sketch_rows(seed, 0, self.shape[1], l, dtype=self.dtype)
        Y = self._timed(lambda: self._mm(omega), l)
        return Y, fast_norm2(self.A)

    def rmatmul(self, Q: np.ndarray):
        Z = self._timed(lambda: self._rmm(np.asarray(Q, dtype=self.dtype)), Q.shape[1])
        return Z, gram64(Z)

    def matmul(self, Z: np.ndarray) -> np.ndarray:
        return self._timed(lambda: self._mm(np.asarray(Z, dtype=self.dtype)), Z.shape[1])

    def norm2(self) -> float:
        return fast_norm2(self.A)

    def gram_matrix(self) -> tuple[np.ndarray, float]:
        r, M = self.shape
        t0 = time.perf_counter()
        G = gram_rows(self.A)
        self.info.gemm_seconds += time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * r * r * M
        self.info.passes += 1
        return G, float(np.trace(G))

    def stream(self, step, l: int) -> np.ndarray:
        r, M = self.shape
        w = stream_width(r, l)
        Z = np.empty((M, l), dtype=self.dtype)
        t0 = time.perf_counter()
        for a in range(0, M, w):
            b = min(M, a + w)
            Z[a:b] = step(a, b, self.A[:, a:b])
        self.info.gemm_seconds += time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * r * M * l
        self.info.passes += 1
        return Z

    # -- long arrays (NumPy) ---------------------------------------------------------------------
    def apply_rows(self, Z: np.ndarray, parts) -> np.ndarray:
        for a, b, C in parts:
            Z[a:b] = Z[a:b] @ np.asarray(C, dtype=Z.dtype)
        return Z

    def gram(self, Z: np.ndarray) -> np.ndarray:
        return gram64(Z)

    def apply(self, Z: np.ndarray, C: np.ndarray) -> np.ndarray:
        return apply_inplace(Z, C)

    def qr(self, Z: np.ndarray):
        return orthonormalize(Z, method="householder", overwrite=True)

    def to_array(self, Z: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(Z, dtype=self.dtype)


def apply_inplace(Z: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``Z C`` for an in-memory long array, in Z's memory a row block at a time where C is square."""
    C = np.asarray(C, dtype=Z.dtype)
    if C.shape[0] == C.shape[1] and Z.flags.writeable:
        step = max(1, (1 << 22) // max(1, Z.shape[1]))
        for r0 in range(0, Z.shape[0], step):
            Z[r0 : r0 + step] = Z[r0 : r0 + step] @ C
        return Z
    return Z @ C


class MaskedArrayPasses(ArrayPasses):
    """The in-memory provider of a matrix with missing entries, for EM-PCA (Roweis 1998).

    The provider holds a filled copy of B: unobserved entries start at 0 and
    :meth:`impute` replaces them with the current model at each EM
    iteration.

    Parameters
    ----------
    B : ndarray, shape (n, m)
    mask : ndarray of bool, shape (n, m)
        True where B is observed.
    info : SvdInfo
    """

    masked = True

    def __init__(self, B: np.ndarray, mask: np.ndarray, info):
        filled = np.where(mask, B, 0).astype(B.dtype)
        super().__init__(filled, info)
        self.mask = mask.T if self.transposed else mask
        self.observed = self.A.copy()
        self._observed2 = fast_norm2(self.observed)

    def impute(self, C: np.ndarray, Z: np.ndarray) -> float:
        """Fill the unobserved entries with ``C Z^T``; the relative error on the observed ones."""
        model = C @ Z.T
        res = np.where(self.mask, self.observed - model, 0).astype(np.float64)
        err = float(np.sqrt(np.sum(res**2) / self._observed2))
        np.copyto(self.A, model.astype(self.dtype), where=~self.mask)
        return err
