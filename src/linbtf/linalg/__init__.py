"""Numerical core: the SVD engine, its kernels, error metrics and k-means.

One home for the numerics that models, bases and acquisition share
(docs/architecture.md section 2.1):

- :mod:`.kernels`: dense kernels written once (the rank rule, ``svd_flip``,
  ``orthonormalize``, the Gram orthonormaliser, ``top_eigh``, the sketch);
- :mod:`.passes`: the pass interface between algorithms and data, and the
  in-memory provider;
- :mod:`.algorithms`: the range finder, randomized SVD, Gram SVD, EM-PCA and
  the adaptive-rank variant, written against the pass interface;
- :mod:`.svd`: :func:`truncated_svd` for arrays, and :func:`run_method`,
  the dispatch the out-of-core and distributed entry points share;
- :mod:`.metrics`: errors of factorizations without forming them.
"""

from .algorithms import adaptive_randomized_svd, empca, gram_svd, randomized_svd, range_finder
from .clustering import kmeans
from .kernels import check_rank, column_blocks, orthonormalize, svd_flip, top_eigh
from .metrics import frobenius_norm2, psnr, rank_for_error, relative_error, row_errors
from .passes import ArrayPasses, Passes
from .svd import METHODS, SvdInfo, SvdResult, choose_method, run_method, truncated_svd

__all__ = [
    "truncated_svd",
    "choose_method",
    "run_method",
    "SvdInfo",
    "SvdResult",
    "METHODS",
    "range_finder",
    "randomized_svd",
    "gram_svd",
    "empca",
    "adaptive_randomized_svd",
    "orthonormalize",
    "svd_flip",
    "check_rank",
    "column_blocks",
    "top_eigh",
    "Passes",
    "ArrayPasses",
    "relative_error",
    "row_errors",
    "frobenius_norm2",
    "psnr",
    "rank_for_error",
    "kmeans",
]
