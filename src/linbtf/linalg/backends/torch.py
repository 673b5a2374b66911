"""The torch backends: products in torch on the CPU (MKL) or on a CUDA device.

Imported only when ``backend="torch"``, ``"torch-cuda"`` or ``"auto"`` with
torch installed asks for it (``pip install 'linbtf[torch]'``, which pins
``torch==2.13.0``).

On the CPU, B and every operand share memory with numpy (``torch.from_numpy``):
nothing is copied. On CUDA, :meth:`TorchBackend.put` copies B to the device
once; a product then moves its (m x l) or (n x l) operand there and the
result back, which is small next to B. float32 matrix products on CUDA run in
full float32: linbtf never turns on TF32 (``torch.backends.cuda.matmul.
allow_tf32``), whose 10-bit mantissa would cost the SVD its accuracy, and
refuses to run while the caller has turned it on.

``A^T @ Y`` has two variants: ``swapped`` (``(Y.T @ A).T``, the default, an
F-ordered result that ``.numpy()`` views without a copy) and ``direct``
(``A.T @ Y``).
"""

from __future__ import annotations

import numpy as np

from ...errors import BackendError
from ._base import Backend

try:
    import torch
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise BackendError("the torch backends need torch: pip install 'linbtf[torch]'") from exc

__all__ = ["TorchBackend", "cuda_available"]


def cuda_available() -> bool:
    """Whether this torch build sees a CUDA device."""
    return bool(torch.cuda.is_available())


class TorchBackend(Backend):
    """Products in torch on ``device`` (``cpu`` or ``cuda[:i]``).

    Parameters
    ----------
    device : str
        ``"cpu"``, ``"cuda"`` or ``"cuda:i"``.

    Raises
    ------
    BackendError
        A CUDA device asked for where torch sees none, or an index beyond the
        devices present.
    """

    TN_VARIANTS = ("swapped", "direct")

    def __init__(self, *, device: str = "cpu"):
        dev = torch.device(device)
        if dev.type == "cuda":
            if not cuda_available():
                raise BackendError(
                    f"backend 'torch-cuda': torch {torch.__version__} sees no CUDA device here "
                    "(a CPU build, or no GPU); use backend='torch' or 'numpy'"
                )
            index = torch.cuda.current_device() if dev.index is None else dev.index
            if not 0 <= index < torch.cuda.device_count():
                raise BackendError(
                    f"backend 'torch-cuda': no CUDA device {index} ({torch.cuda.device_count()} present)"
                )
            dev = torch.device("cuda", index)
            self.name = "torch-cuda"
        elif dev.type == "cpu":
            self.name = "torch"
        else:
            raise BackendError(f"torch backend: device {device!r} is neither cpu nor cuda")
        self.torch_device = dev
        self.device = str(dev)

    def _check_precision(self):
        if self.torch_device.type == "cuda" and torch.backends.cuda.matmul.allow_tf32:
            raise BackendError(
                "backend 'torch-cuda': torch.backends.cuda.matmul.allow_tf32 is on; TF32 "
                "products lose float32 accuracy: turn it off for the SVD"
            )

    def put(self, A):
        self._check_precision()
        t = torch.from_numpy(A)
        return t if self.torch_device.type == "cpu" else t.to(self.torch_device)

    def to_backend(self, X):
        t = torch.from_numpy(X)
        return t if self.torch_device.type == "cpu" else t.to(self.torch_device)

    def to_numpy(self, Y):
        # .cpu() is the identity on the CPU; .numpy() of a transposed tensor is a strided view.
        return Y.cpu().numpy()

    def synchronize(self):
        if self.torch_device.type == "cuda":
            torch.cuda.synchronize(self.torch_device)

    def as_tensor(self, X: np.ndarray):
        """A numpy array as a tensor on this backend's device (shared memory on the CPU)."""
        return self.to_backend(np.asarray(X))

    # Row blocks of 2^22 entries, as the numpy versions: float64 temporaries of 32 MiB, not of Y's size.
    def short_gram(self, Y):
        T = self.to_backend(np.ascontiguousarray(Y))
        G = torch.zeros((T.shape[1], T.shape[1]), dtype=torch.float64, device=T.device)
        step = max(1, (1 << 22) // max(1, T.shape[1]))
        for r0 in range(0, T.shape[0], step):
            blk = T[r0 : r0 + step].double()
            G.addmm_(blk.T, blk)
        return G.cpu().numpy()

    def short_apply(self, Y, C):
        T = self.to_backend(np.ascontiguousarray(Y))
        Ct = torch.from_numpy(np.ascontiguousarray(C, dtype=np.float64)).to(T.device)
        out = torch.empty((T.shape[0], Ct.shape[1]), dtype=T.dtype, device=T.device)
        step = max(1, (1 << 22) // max(1, T.shape[1]))
        for r0 in range(0, T.shape[0], step):
            out[r0 : r0 + step] = T[r0 : r0 + step].double() @ Ct
        return out.cpu().numpy()
