"""Pass providers that run on an array backend: the in-memory provider with numpy or torch products.

The SVD algorithms (:mod:`linbtf.linalg.algorithms`) see the data only
through a provider of :class:`~linbtf.linalg.passes.Passes`; these providers
are :class:`~linbtf.linalg.passes.ArrayPasses` with the products and the
long-array kernels of a backend, so no algorithm changes:

:class:`NumpyPasses`
    numpy products in the orientation calibrated for the shape
    (:mod:`linbtf.linalg.backends.numpy`); long arrays numpy.
:class:`TorchPasses`
    torch products and long-array kernels (the Gram sums, ``Z C``, the
    Householder QR) on the CPU or a CUDA device. On the CPU, long arrays are
    numpy arrays sharing memory with torch (no copies; the in-memory
    algorithms that index them keep working); on CUDA they are device tensors
    and never cross the bus: only the short-side (r x l) products and the
    final factor do, and B is copied to the device once.

:func:`make_passes` builds the provider a ``backend=`` name asks for.
"""

from __future__ import annotations

import numpy as np

from ...errors import BackendError
from ..kernels import GRAM_BLOCK_ENTRIES, fast_norm2, sketch_rows
from ..passes import ArrayPasses
from .orth import gram_qr
from .select import choose, get_backend

__all__ = ["NumpyPasses", "TorchPasses", "make_passes", "check_backend"]


class NumpyPasses(ArrayPasses):
    """:class:`~linbtf.linalg.passes.ArrayPasses` whose products use a backend :class:`Operand`.

    Parameters
    ----------
    B : ndarray, shape (n, m)
    info : SvdInfo
    backend : Backend, optional
        Default numpy.
    """

    def __init__(self, B: np.ndarray, info, *, backend=None, transpose: bool = True):
        super().__init__(B, info, transpose=transpose)
        self.backend = backend or get_backend("numpy")
        self.op = self.backend.operand(self.A)

    def _mm(self, X):
        return self.op.right(X)

    def _rmm(self, Q):
        return self.op.left(Q)

    def orthonormalize_short(self, Y, *, values: bool = False):
        """Q, R (and Y's singular values) of a short-side (r x l) array from its float64 Gram
        (:func:`~linbtf.linalg.backends.orth.gram_qr`)."""
        return gram_qr(self.backend, Y, values=values)


class TorchPasses(ArrayPasses):
    """The in-memory provider on a torch backend (CPU or CUDA); see the module notes.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        float32 or float64; never modified.
    info : SvdInfo
    backend : TorchBackend
    """

    def __init__(self, B: np.ndarray, info, backend, *, transpose: bool = True):
        super().__init__(B, info, transpose=transpose)
        import torch

        self._torch = torch
        self.backend = backend
        self.op = backend.operand(self.A)  # one copy to the device on CUDA, a view on the CPU
        self.on_device = backend.device != "cpu"

    def orthonormalize_short(self, Y, *, values: bool = False):
        """Q, R (and Y's singular values) of a short-side (r x l) array from its float64 Gram,
        products in torch."""
        return gram_qr(self.backend, Y, values=values)

    # -- conversions -----------------------------------------------------------------------------
    def _t(self, Z):
        """A long array as a tensor (a view of a numpy one)."""
        return self._torch.from_numpy(Z) if isinstance(Z, np.ndarray) else Z

    def _long(self, T):
        """A tensor result as this provider's long array."""
        return T if self.on_device else T.numpy()

    def _timed_sync(self, fn, cols: int):
        def run():
            out = fn()
            self.backend.synchronize()
            return out

        return self._timed(run, cols)

    # -- passes ----------------------------------------------------------------------------------
    def sketch(self, l: int, seed: int):
        omega = sketch_rows(seed, 0, self.shape[1], l, dtype=self.dtype)  # the same Omega as every provider
        Y = self._timed_sync(lambda: self.op.right(omega), l)
        return Y, self.norm2()

    def rmatmul(self, Q):
        Qb = self.backend.to_backend(np.ascontiguousarray(Q, dtype=self.dtype))
        Z = self._timed_sync(lambda: self.op.left_backend(Qb), Q.shape[1])
        return self._long(Z), self.gram(Z)

    def matmul(self, Z):
        Zt = self._t(Z)
        return self._timed_sync(lambda: self.backend.to_numpy(self.op.right_backend(Zt)), Zt.shape[1])

    def norm2(self) -> float:
        if not self.on_device:
            return fast_norm2(self.A)
        A = self.op.data
        step = max(1, GRAM_BLOCK_ENTRIES // max(1, A.shape[1]))
        return float(sum(float((A[r0 : r0 + step].double() ** 2).sum()) for r0 in range(0, A.shape[0], step)))

    def gram_matrix(self):
        torch = self._torch
        r, M = self.shape
        A = self.op.data_as_B()  # (r, M), whatever the layout on the device
        G = torch.zeros((r, r), dtype=torch.float64, device=A.device)
        step = max(1, GRAM_BLOCK_ENTRIES // max(1, r))

        def run():
            for j0 in range(0, M, step):
                X = A[:, j0 : j0 + step].double()
                G.addmm_(X, X.T)
            self.backend.synchronize()

        self._timed(run, r)
        out = G.cpu().numpy()
        return out, float(np.trace(out))

    # -- long arrays -----------------------------------------------------------------------------
    def gram(self, Z) -> np.ndarray:
        torch = self._torch
        Zt = self._t(Z)
        l = Zt.shape[1]
        G = torch.zeros((l, l), dtype=torch.float64, device=Zt.device)
        step = max(1, GRAM_BLOCK_ENTRIES // (4 * max(1, l)))
        for r0 in range(0, Zt.shape[0], step):
            blk = Zt[r0 : r0 + step].double()
            G.addmm_(blk.T, blk)
        return G.cpu().numpy()

    def apply(self, Z, C):
        torch = self._torch
        Zt = self._t(Z)
        Ct = torch.from_numpy(np.ascontiguousarray(C, dtype=self.dtype)).to(Zt.device)
        if Ct.shape[0] == Ct.shape[1] and not (isinstance(Z, np.ndarray) and not Z.flags.writeable):
            # In Z's memory a row block at a time: no second M x l array.
            step = max(1, (1 << 22) // max(1, Zt.shape[1]))
            for r0 in range(0, Zt.shape[0], step):
                Zt[r0 : r0 + step] = Zt[r0 : r0 + step] @ Ct
            return Z if isinstance(Z, np.ndarray) else Zt
        return self._long(Zt @ Ct)

    def qr(self, Z):
        P, R = self._torch.linalg.qr(self._t(Z), mode="reduced")
        return self._long(P), R.cpu().numpy().astype(np.float64)

    def to_array(self, Z) -> np.ndarray:
        Zt = self._t(Z)
        return np.ascontiguousarray(Zt.cpu().numpy(), dtype=self.dtype)


def check_backend(backend, *, masked: bool = False) -> None:
    """Refuse an unknown ``backend=`` name, or a non-numpy one for a matrix with missing entries."""
    from .names import BACKENDS

    if backend != "auto":
        get_backend(backend)  # names, installation and devices checked there
    if masked and backend not in ("numpy", "auto"):
        raise BackendError(
            f"backend {backend!r}: EM-PCA with missing entries (mask=) runs on numpy only; "
            f"use backend='numpy' (backends: {', '.join(BACKENDS)})"
        )


def make_passes(B: np.ndarray, info, *, backend: str = "numpy", l: int | None = None, transpose: bool = True):
    """The in-memory provider of ``B`` on ``backend``, and why it was chosen.

    Parameters
    ----------
    B : ndarray, shape (n, m)
    info : SvdInfo
    backend : {"numpy", "torch", "torch-cuda", "torch-cuda:i", "auto"}
        ``auto``: :func:`linbtf.linalg.backends.choose` on the pass shape
        (needs ``l``); small problems stay on numpy unmeasured.
    l : int, optional
        Width of the pass operands (rank plus oversampling), for ``auto``.
    transpose : bool
        Present a tall B as its transpose (see :class:`~linbtf.linalg.passes.ArrayPasses`).

    Returns
    -------
    provider : ArrayPasses
    reason : str
        Empty unless ``auto`` chose.
    """
    reason = ""
    if backend == "auto":
        if l is None:
            raise BackendError("backend 'auto' needs the pass width l (rank plus oversampling)")
        A = B.T if transpose and B.shape[0] > B.shape[1] else B
        choice = choose(A, l)
        be, reason = choice.backend, choice.reason
    else:
        be = get_backend(backend)
    if be.name == "numpy":
        return NumpyPasses(B, info, backend=be, transpose=transpose), reason
    return TorchPasses(B, info, be, transpose=transpose), reason
