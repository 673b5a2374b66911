"""Array backends for the passes of the SVD engine: numpy (default), torch on CPU or CUDA.

A pass of the truncated SVD is one product with the data matrix B, either
``B @ X`` (the *right* product, X of shape (m, l)) or ``B^T @ Q`` (the
*left* product, Q of shape (n, l)). A backend computes both for a numpy B of
either memory layout, numpy in and numpy out, float32 staying float32, in
the orientation its BLAS runs fastest:

``numpy``
    numpy's own BLAS (OpenBLAS in the wheels). Always available.
``torch``
    torch on the CPU (MKL in the x86 wheels), sharing B's memory (no copy).
    Needs the optional extra: ``pip install 'linbtf[torch]'``.
``torch-cuda``
    torch on a CUDA device: B is copied to the device once
    (:meth:`Backend.operand`), each product moves only X and the result.
    float32 products run in full float32 (TF32 is not enabled).
``auto``
    The fastest of the available ones for the pass shape, measured on a
    block of the real operands (:func:`choose`); small problems stay on
    numpy without measuring.

Every backend module is imported only when its backend is asked for (as
tensorly does), so ``import linbtf`` never imports torch.

The products reduce to two kernels of a C-ordered matrix A: ``A @ X``
("NN": OpenBLAS' and MKL's fast kernel) and ``A^T @ Y`` ("TN"). A C-ordered
B is A; an F-ordered B (the transpose view of a C array, as the engine sees a
tall matrix) is A^T, so its right product is the TN one. TN ran at 99 GFLOP/s
against NN's 236 in numpy on a 2-core Skylake for a 22,801 x 8,192 float32
matrix (issue 16), so each backend measures the ways it can compute TN once
per shape and keeps the fastest (:mod:`linbtf.linalg.backends._base`).

Examples
--------
>>> import numpy as np
>>> from linbtf.linalg.backends import get_backend
>>> B = np.random.default_rng(0).standard_normal((300, 500)).astype(np.float32)
>>> op = get_backend("numpy").operand(B)
>>> X = np.ones((500, 4), np.float32)
>>> bool(np.allclose(op.right(X), B @ X, rtol=1e-5, atol=1e-3)), op.right(X).dtype
(True, dtype('float32'))
"""

from __future__ import annotations

from ...deprecation import moved_modules
from ...errors import BackendError
from ._base import Backend, Operand, pass_flops
from .names import BACKENDS, available, torch_installed
from .select import choose, get_backend, operand

# The backends' pass providers were backends/passes.py, beside linalg/passes.py (the pass protocol): one
# name per thing, the old path imports .providers with a DeprecationWarning.
moved_modules({f"{__name__}.passes": f"{__name__}.providers"})

__all__ = [
    "BACKENDS",
    "Backend",
    "Operand",
    "BackendError",
    "available",
    "choose",
    "get_backend",
    "operand",
    "pass_flops",
    "torch_installed",
]
