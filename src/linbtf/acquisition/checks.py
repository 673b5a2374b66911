"""Input checks shared by the acquisition modules: bases, budgets, rows, measurements, channels."""

from __future__ import annotations

import numpy as np

from ..basis import Basis
from ..errors import AcquisitionError, SamplingError, ShapeError
from ..linalg.kernels import column_blocks
from ..sampling import Sampling, as_rows

__all__ = [
    "EPS32",
    "basis_parts",
    "check_sampling",
    "check_budget",
    "check_rows",
    "check_measured",
    "transform_of",
    "check_channel",
]

#: Machine epsilon of float32, the precision bases are stored in.
EPS32 = float(np.finfo(np.float32).eps)


def basis_parts(U) -> tuple[np.ndarray, np.ndarray | None, Sampling | None]:
    """(U as float64 (n, k), singular values or None, sampling or None) of a Basis or a matrix."""
    if isinstance(U, Basis):
        return np.asarray(U.U, dtype=np.float64), np.asarray(U.S, dtype=np.float64), U.sampling
    U = np.asarray(U)
    if U.ndim != 2 or U.shape[0] < 1 or U.shape[1] < 1:
        raise ShapeError(f"the basis must be an (n, k) matrix, got shape {U.shape}")
    if not np.issubdtype(U.dtype, np.number):
        raise ShapeError(f"the basis must be numeric, got dtype {U.dtype}")
    U = np.asarray(U, dtype=np.float64)
    if not np.isfinite(U).all():
        raise ShapeError("the basis holds NaN or Inf")
    return U, None, None


def check_sampling(basis_sampling: Sampling | None, sampling: Sampling | None, what: str) -> None:
    if basis_sampling is None or sampling is None:
        return
    if basis_sampling != sampling:
        raise SamplingError(
            f"the basis was trained on the sampling {basis_sampling.name!r} ({basis_sampling.n} pairs), "
            f"but {what} uses {sampling.name!r} ({sampling.n} pairs): a basis only fits its own sampling"
        )


def check_budget(budget, n: int) -> int:
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)):
        raise AcquisitionError(f"the budget must be an integer number of images, got {budget!r}")
    if not 1 <= budget <= n:
        raise AcquisitionError(
            f"a budget of {budget} images is impossible: it must lie in [1, {n}] (the sampling has {n} angle pairs)"
        )
    return int(budget)


def check_rows(rows, n: int) -> np.ndarray:
    rows = as_rows(rows, n)
    uniq, counts = np.unique(rows, return_counts=True)
    if (counts > 1).any():
        raise AcquisitionError(f"angle pair(s) {uniq[counts > 1][:5].tolist()} selected more than once")
    return rows


def check_measured(measured, rows: np.ndarray) -> np.ndarray:
    measured = np.asarray(measured)
    if measured.ndim != 2 or measured.shape[0] != rows.size:
        raise ShapeError(
            f"measured values must have shape ({rows.size}, m) for {rows.size} selected rows, got {measured.shape}"
        )
    if not np.issubdtype(measured.dtype, np.number):
        raise ShapeError(f"measured values must be numeric, got dtype {measured.dtype}")
    for cols in column_blocks(*measured.shape):
        bad = ~np.isfinite(measured[:, cols])
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise AcquisitionError(
                f"measured values hold NaN or Inf: first at measured row {i} "
                f"(angle pair {rows[i]}), column {cols.start + j}"
            )
    return measured


def transform_of(channel: str) -> str:
    """What a channel's values are: ``"log"`` (log Y), ``"ratio"`` (U/Y, V/Y) or ``"linear"`` (Y, R, ...)."""
    if channel.lower().startswith("log"):
        return "log"
    if "/" in channel:
        return "ratio"
    return "linear"


def check_channel(U, channel: str | None, what: str) -> None:
    """Refuse a Basis that codes another channel (or transform) than the data's ``channel``.

    A plain matrix carries no channel and is taken as it is.
    """
    if channel is None or not isinstance(U, Basis):
        return
    if U.channel != channel:
        raise AcquisitionError(
            f"the basis codes {U.channel!r} ({transform_of(U.channel)}, colour model {U.color_model!r}) but "
            f"{what} is {channel!r} ({transform_of(channel)}): train the basis on the data's channel"
        )
