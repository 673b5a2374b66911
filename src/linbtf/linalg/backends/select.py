"""Picking a backend: by name, or ``auto`` by measuring the candidates on the real pass shape."""

from __future__ import annotations

import threading

import numpy as np

from ...errors import BackendError
from ._base import CALIBRATION_SIDE, Backend, pass_flops

__all__ = ["get_backend", "choose", "Choice", "operand"]

#: Passes below this many flops (about 0.1 s at this machine's SGEMM rate) stay on numpy: measuring
#: the candidates (and importing torch, about 1.5 s) would cost more than any backend could save.
AUTO_MIN_FLOPS = 2e10

_CHOICES: dict = {}
_INSTANCES: dict = {}
_LOCK = threading.Lock()


def get_backend(name: str = "numpy", *, calibrated: bool = False) -> Backend:
    """The backend called ``name`` (one instance per name, calibration and process).

    Parameters
    ----------
    name : {"numpy", "torch", "torch-cuda", "torch-cuda:i"}
        ``auto`` needs the shape of the problem: use :func:`choose`.
    calibrated : bool
        Pick the way of each ``A^T @ Y`` product by timing (what ``auto``
        uses; the last bits of results may then differ between runs).

    Raises
    ------
    BackendError
        Unknown name, torch not installed, or no CUDA device.
    """
    from .names import BACKENDS

    if not isinstance(name, str):
        raise BackendError(f"backend must be a name, one of {BACKENDS}; got {name!r}")
    if name == "auto":
        raise BackendError("backend 'auto' depends on the problem: use linbtf.linalg.backends.choose(B, l)")
    base, _, index = name.partition(":")
    if base not in BACKENDS or (index and base != "torch-cuda") or (index and not index.isdigit()):
        raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)} (torch-cuda:i for device i)")
    with _LOCK:
        hit = _INSTANCES.get((name, calibrated))
    if hit is not None:
        return hit
    be: Backend
    if base == "numpy":
        from .numpy import NumpyBackend

        be = NumpyBackend()
    else:
        try:
            from .torch import TorchBackend
        except ImportError as exc:  # torch installed but broken
            raise BackendError(f"backend {name!r}: torch does not import ({exc}); pip install 'linbtf[torch]'") from exc
        be = TorchBackend(device="cpu" if base == "torch" else "cuda" + (f":{index}" if index else ""))
    be.calibrated = bool(calibrated)
    with _LOCK:
        _INSTANCES[(name, calibrated)] = be
    return be


class Choice:
    """What ``auto`` picked for one pass shape, and why.

    Attributes
    ----------
    backend : Backend
    reason : str
        One line: the measured rates of every candidate, or why none was measured.
    rates : dict
        ``{backend name: (right GFLOP/s, left GFLOP/s)}`` as measured (empty when not measured).
    """

    def __init__(self, backend: Backend, reason: str, rates: dict | None = None):
        self.backend, self.reason, self.rates = backend, reason, rates or {}

    def __repr__(self) -> str:
        return f"<auto -> {self.backend.name}: {self.reason}>"


def choose(B, l: int, *, candidates=None) -> Choice:
    """The fastest available backend for passes of width ``l`` over ``B``, measured and cached.

    Each candidate runs one ``A @ X`` and every way of ``A^T @ Y`` on a block
    of B of at most 4,096 x 4,096 (a view on the CPU, a copy on a device) with
    random operands; the estimate of a power iteration is one of each at the
    measured rates, plus, for a device, copying B there once, spread over
    three iterations. The choice is cached per dtype and (log2-rounded) shape.

    Parameters
    ----------
    B : ndarray, shape (n, m)
    l : int
        Columns of the pass operands (rank plus oversampling).
    candidates : sequence of str, optional
        Backends to consider (default: :func:`linbtf.linalg.backends.available`).

    Returns
    -------
    Choice
    """
    from .names import available

    B = np.asarray(B)
    if B.ndim != 2:
        raise BackendError(f"backend 'auto' needs a matrix, got shape {B.shape}")
    n, m = B.shape
    flops = pass_flops(n, m, l)
    if flops < AUTO_MIN_FLOPS and candidates is None:
        return Choice(
            get_backend("numpy", calibrated=True),
            f"a pass of {flops / 1e9:.1f} GFLOP is too small to gain from another backend: numpy, not measured",
        )
    names = tuple(candidates) if candidates is not None else tuple(available())
    A = B if B.flags.c_contiguous or not B.flags.f_contiguous else B.T
    key = (str(B.dtype), round(np.log2(n)), round(np.log2(m)), round(np.log2(max(l, 1))), names)
    with _LOCK:
        hit = _CHOICES.get(key)
    if hit is not None:
        return hit
    h, w = min(A.shape[0], CALIBRATION_SIDE), min(A.shape[1], CALIBRATION_SIDE)
    block = A[:h, :w]
    gen = np.random.default_rng(0)
    X = gen.standard_normal((w, l), dtype=np.float32).astype(A.dtype, copy=False)
    Y = gen.standard_normal((h, l), dtype=np.float32).astype(A.dtype, copy=False)
    bflops = pass_flops(h, w, l)
    rates, seconds = {}, {}
    for name in names:
        be = get_backend(name, calibrated=True)
        Ab, Xb, Yb = (
            be.put(np.ascontiguousarray(block) if be.device != "cpu" else block),
            be.to_backend(X),
            be.to_backend(Y),
        )
        nn = be.measure(lambda: be.to_numpy(be.nn(Ab, Xb)), bflops)  # noqa: B023 - called within this iteration
        tn = be.measure_tn(Ab, Yb)
        be.remember_tn(A.shape, A.dtype, l, tn)
        rates[name] = (nn, max(tn.values()))
        seconds[name] = flops / 1e9 * (1 / rates[name][0] + 1 / rates[name][1])
        if be.device != "cpu":
            put_rate = be.measure(lambda: be.put(np.ascontiguousarray(block)), float(block.nbytes), repeats=1)  # noqa: B023 - called within this iteration
            seconds[name] += B.nbytes / (put_rate * 1e9) / 3  # "GFLOP/s" of a byte count: GB/s
    best = min(names, key=lambda nm: seconds[nm])
    listing = ", ".join(f"{nm} {r[0]:.0f}/{r[1]:.0f}" for nm, r in rates.items())
    reason = f"{best}: fastest measured pass pair (B X / B^T Q GFLOP/s on a {h} x {w} block, l = {l}: {listing})"
    choice = Choice(get_backend(best, calibrated=True), reason, rates)
    with _LOCK:
        _CHOICES[key] = choice
    return choice


def operand(B, *, backend: str = "numpy", l: int):
    """B held by the backend called ``backend`` for products of width ``l``; ``auto`` measures.

    The one entry point of the library's other products (a basis projection,
    a sparse reconstruction, demultiplexing) into the backends.

    Parameters
    ----------
    B : ndarray, shape (n, m)
    backend : {"numpy", "torch", "torch-cuda", "torch-cuda:i", "auto"}
        ``auto``: :func:`choose` on B and ``l`` (small products stay on numpy).
    l : int
        Columns of the operands B will be multiplied with.

    Returns
    -------
    Operand
    """
    be = choose(B, l).backend if backend == "auto" else get_backend(backend)
    return be.operand(B)
