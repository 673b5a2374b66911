"""The numpy backend: numpy's own BLAS, no copies, three ways to compute ``A^T @ Y``.

``swapped`` (the default)
    ``(Y.T @ A).T``: the transposed operand is the small Y; the result is an
    F-ordered view, no copy. One thread of this machine's OpenBLAS ran it at
    105 GFLOP/s against 93 for ``direct`` and 111 for ``A @ X``
    (22,801 x 8,192 float32, 153 columns; benchmarks/backends.py).
``direct``
    ``A.T @ Y``: numpy hands the transposed big matrix to the BLAS.
``split``
    ``A[:, part].T @ Y`` for one column part per core, each on one BLAS
    thread, in Python threads (numpy releases the GIL): the parts write
    disjoint rows of one output, so nothing is summed or copied. OpenBLAS'
    own threading of this product scaled poorly with two threads in issue 16's
    measurement (99 GFLOP/s against 236 for ``A @ X``).
"""

from __future__ import annotations

import numpy as np

from ..kernels import cores, run_parts
from ._base import Backend

__all__ = ["NumpyBackend"]


class NumpyBackend(Backend):
    """Products with numpy's BLAS on the host (the default backend)."""

    name = "numpy"
    device = "cpu"
    TN_VARIANTS = ("swapped", "direct", "split") if cores() > 1 else ("swapped", "direct")

    def put(self, A):
        return A

    def to_backend(self, X):
        return X

    def to_numpy(self, Y):
        return Y

    def tn_variant(self, A, Y, variant):
        return _split_tn(A, Y) if variant == "split" else super().tn_variant(A, Y, variant)


def _split_tn(A: np.ndarray, Y: np.ndarray) -> np.ndarray:
    m = A.shape[1]
    parts = min(cores(), max(1, m // 64))
    out = np.empty((m, Y.shape[1]), dtype=np.result_type(A, Y))
    edges = np.linspace(0, m, parts + 1).astype(int)

    def part(i):
        s = slice(edges[i], edges[i + 1])
        np.matmul(A[:, s].T, Y, out=out[s])

    run_parts(part, list(range(parts)))  # each part on one BLAS thread, the parts on the cores
    return out
