"""Numerical core: truncated SVD backends, error metrics and k-means.

One home for the numerics that models, bases and acquisition share
(DESIGN.md section 2.1).
"""

from .clustering import kmeans
from .metrics import frobenius_norm2, psnr, rank_for_error, relative_error, row_errors
from .svd import METHODS, SvdInfo, plan, truncated_svd

__all__ = [
    "truncated_svd",
    "plan",
    "SvdInfo",
    "METHODS",
    "relative_error",
    "row_errors",
    "frobenius_norm2",
    "psnr",
    "rank_for_error",
    "kmeans",
]
