"""Apparent BTFs (den Brok, Steinhausen, Hullin, Klein, WSCG 2014): affine models of 3 x 3 texel patches.

References
----------
.. [1] D. den Brok, H. C. Steinhausen, M. B. Hullin, R. Klein, "Patch-based
   sparse reconstruction of material BTFs", Journal of WSCG 22(2), 2014.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import ShapeError
from ...linalg.kernels import column_blocks
from ...linalg.metrics import relative_difference
from ...sampling import Sampling
from ..checks import EPS32, basis_parts, check_measured, check_rows

__all__ = ["PatchModel", "train_patches", "reconstruct_patches", "select_patch_model"]

PATCH = 3


@dataclass
class PatchModel:
    """Affine models of 3 x 3 texel patches, one per cluster (an apparent BTF).

    A patch is the 9 coefficient vectors (over the per-texel basis U) of its
    texels, row-major within the patch: a vector of length 9 k. Cluster c
    models it as ``mean[c] + W[c] y``.

    Attributes
    ----------
    U : ndarray, shape (n, k), float32
        Per-texel ABRDF basis.
    mean : ndarray, shape (C, 9 k), float64
    W : list of ndarray, each (9 k, q_c), float64
        Orthonormal columns, q_c <= q.
    sampling : Sampling or None
    """

    U: np.ndarray
    mean: np.ndarray
    W: list
    sampling: Sampling | None = None

    @property
    def clusters(self) -> int:
        return self.mean.shape[0]

    @property
    def k(self) -> int:
        return self.U.shape[1]


def _patches(X: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """All overlapping 3 x 3 patches of a coefficient image: (P, 9, k), P = (h - 2)(w - 2)."""
    h, w = shape
    k = X.shape[0]
    cube = X.reshape(k, h, w)
    win = np.lib.stride_tricks.sliding_window_view(cube, (PATCH, PATCH), axis=(1, 2))  # (k, h-2, w-2, 3, 3)
    return np.ascontiguousarray(win.transpose(1, 2, 3, 4, 0)).reshape(-1, PATCH * PATCH, k)


def _check_patch_shape(shape) -> tuple[int, int]:
    h, w = (int(v) for v in shape)
    if h < PATCH or w < PATCH:
        raise ShapeError(f"3 x 3 patches need a sample of at least 3 x 3 texels, got {h} x {w}")
    return h, w


def train_patches(
    U,
    training: Sequence[tuple[np.ndarray, tuple[int, int]]],
    *,
    clusters: int = 8,
    q: int = 16,
    cluster_dims: int = 16,
    rng=0,
) -> PatchModel:
    """Fit an apparent BTF: k-means clusters of 3 x 3 patches, an affine model per cluster.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
        Per-texel basis the patches are coded over.
    training : sequence of (B, (h, w))
        Training matrices (n, h w) of one channel with their spatial shapes.
    clusters : int
        Number of clusters C.
    q : int
        Dimension of each cluster's model (capped by its patch count - 1).
    cluster_dims : int
        Leading coefficients per texel used for the clustering (9 x this
        features; the leading basis vectors carry most of the energy).
    rng : seed of k-means.

    Returns
    -------
    PatchModel
    """
    from ...linalg import kmeans

    U64, _, bsamp = basis_parts(U)
    n, k = U64.shape
    U32 = U64.astype(np.float32)
    feats = []
    for B, shape in training:
        B = np.asarray(B)
        if B.ndim != 2 or B.shape[0] != n:
            raise ShapeError(f"training matrix of shape {B.shape} does not fit a basis with {n} rows")
        h, w = _check_patch_shape(shape)
        if B.shape[1] != h * w:
            raise ShapeError(f"training matrix has {B.shape[1]} columns for a {h} x {w} sample")
        X = (B.T.astype(np.float32) @ U32).T.astype(np.float64)
        feats.append(_patches(X, (h, w)).reshape(-1, PATCH * PATCH * k))
    if not feats:
        raise ShapeError("train_patches needs at least one training matrix")
    Z = np.vstack(feats)  # (P, 9k)
    cd = min(cluster_dims, k)
    lead = Z.reshape(-1, PATCH * PATCH, k)[:, :, :cd].reshape(Z.shape[0], -1)
    if not 1 <= clusters <= Z.shape[0]:
        raise ShapeError(f"cannot make {clusters} clusters of {Z.shape[0]} training patches")
    _, labels = kmeans(lead.T, clusters, rng=rng)
    means, Ws = [], []
    for c in range(clusters):
        Zc = Z[labels == c]
        if Zc.shape[0] == 0:
            continue  # k-means may leave a cluster empty; it has no model
        mu = Zc.mean(axis=0)
        qc = min(q, Zc.shape[0] - 1)
        if qc > 0:
            _, sv, Vt = np.linalg.svd(Zc - mu, full_matrices=False)
            qc = int(min(qc, np.count_nonzero(sv > sv[0] * 1e-9)))
            Ws.append(Vt[:qc].T)
        else:
            Ws.append(np.zeros((Z.shape[1], 0)))
        means.append(mu)
    return PatchModel(U32, np.array(means), Ws, bsamp)


def reconstruct_patches(
    model: PatchModel, rows, measured, shape: tuple[int, int], *, return_labels: bool = False, chunk: int | None = None
):
    """Sparse reconstruction with an apparent BTF (den Brok et al. 2014).

    For each 3 x 3 patch of the sample, every cluster's affine model is
    fitted to the patch's measured values by least squares; the cluster with
    the smallest residual wins. Each texel's coefficients are the average over
    the patches covering it, and ``B = U X``.

    Parameters
    ----------
    model : PatchModel
    rows : array_like of int, shape (s,)
    measured : ndarray, shape (s, m)
    shape : (h, w)
        Spatial shape, h w = m, both >= 3.
    return_labels : bool
        Also return the chosen cluster of each patch, shape (h - 2, w - 2).
    chunk : int, optional
        Patches solved at once (bounded memory).

    Returns
    -------
    ndarray, shape (n, m), float32
    """
    n, k = model.U.shape
    rows = check_rows(rows, n)
    measured = check_measured(measured, rows)
    h, w = _check_patch_shape(shape)
    if measured.shape[1] != h * w:
        raise ShapeError(f"measured values have {measured.shape[1]} columns for a {h} x {w} sample")
    s = rows.size
    MU = model.U[rows].astype(np.float64)  # (s, k)
    # per cluster: the patch model seen through the measurement, (9 s, q_c), and its pseudo-inverse
    ops = []
    for c in range(model.clusters):
        Wc = model.W[c].reshape(PATCH * PATCH, k, -1)
        Ac = np.einsum("sk,tkq->tsq", MU, Wc).reshape(PATCH * PATCH * s, -1)
        mc = (model.mean[c].reshape(PATCH * PATCH, k) @ MU.T).reshape(-1)
        if Ac.shape[1]:
            Q, R = np.linalg.qr(Ac)
            ok = np.abs(np.diag(R)) > np.abs(R).max() * max(Ac.shape) * EPS32
            Q = Q[:, ok]
            pinv = np.linalg.pinv(Ac)
        else:
            Q, pinv = np.zeros((Ac.shape[0], 0)), np.zeros((0, Ac.shape[0]))
        ops.append((Q, pinv, mc))
    bp = _patches(measured.astype(np.float64), (h, w)).reshape(-1, PATCH * PATCH * s)  # (P, 9 s)
    P = bp.shape[0]
    chunk = chunk or max(1, (1 << 22) // (PATCH * PATCH * max(s, k)))
    sums = np.zeros((k, h, w))
    counts = np.zeros((h, w))
    labels = np.empty(P, dtype=np.int64)
    py, px = np.divmod(np.arange(P), w - PATCH + 1)
    for p0 in range(0, P, chunk):
        sl = slice(p0, min(P, p0 + chunk))
        b = bp[sl]
        best = np.full(b.shape[0], np.inf)
        for c, (Q, _, mc) in enumerate(ops):
            r = b - mc
            proj = r @ Q
            res = np.einsum("ij,ij->i", r, r) - np.einsum("ij,ij->i", proj, proj)
            better = res < best
            best[better] = res[better]
            labels[sl][better] = c
        for c in np.unique(labels[sl]):
            idx = np.flatnonzero(labels[sl] == c) + p0
            _, pinv, mc = ops[c]
            y = (bp[idx] - mc) @ pinv.T  # (|idx|, q_c)
            Xp = (model.mean[c][None] + y @ model.W[c].T).reshape(-1, PATCH, PATCH, k)
            for dy in range(PATCH):
                for dx in range(PATCH):
                    np.add.at(sums.transpose(1, 2, 0), (py[idx] + dy, px[idx] + dx), Xp[:, dy, dx])
                    np.add.at(counts, (py[idx] + dy, px[idx] + dx), 1.0)
    X = (sums / counts[None]).reshape(k, h * w).astype(np.float32)
    out = np.empty((n, h * w), dtype=np.float32)
    for cols in column_blocks(n, h * w):
        out[:, cols] = model.U @ X[:, cols]
    return (out, labels.reshape(h - 2, w - 2)) if return_labels else out


def select_patch_model(
    U,
    training: Sequence[tuple[np.ndarray, tuple[int, int]]],
    validation: Sequence[tuple[np.ndarray, tuple[int, int]]],
    rows,
    *,
    clusters: Sequence[int] = (1, 2, 4, 8, 16),
    q: int = 16,
    cluster_dims: int = 16,
    refit: bool = True,
    rng=0,
) -> tuple[PatchModel, dict[int, float]]:
    """An apparent BTF whose cluster count is chosen by held-out reconstruction error.

    Each candidate count is trained on ``training`` and scored by the mean
    relative error of :func:`reconstruct_patches` on the ``validation``
    materials measured at ``rows`` (materials of the same kind, never the one
    finally reconstructed). The winner is retrained on training and
    validation together (``refit``), so no material is wasted.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
    training, validation : sequence of (B, (h, w))
        Matrices (n, h w) of one channel with their shapes; validation non-empty.
    rows : array_like of int
        The measured rows the model will be used with.
    clusters : sequence of int
        Candidate cluster counts (those above the training patch count are skipped).
    q, cluster_dims, rng
        As for :func:`train_patches`.
    refit : bool
        Retrain the chosen count on training + validation.

    Returns
    -------
    model : PatchModel
    errors : dict int -> float
        Mean held-out relative error of each candidate count.
    """
    if not validation:
        raise ShapeError("select_patch_model needs at least one validation material")
    shapes = [_check_patch_shape(shape) for _, shape in training]
    patches = sum((h - PATCH + 1) * (w - PATCH + 1) for h, w in shapes)
    candidates = sorted({int(c) for c in clusters if 1 <= int(c) <= patches})
    if not candidates:
        raise ShapeError(f"no candidate cluster count in {list(clusters)} fits {patches} training patches")
    errors = {}
    for c in candidates:
        model = train_patches(U, training, clusters=c, q=q, cluster_dims=cluster_dims, rng=rng)
        errs = []
        for B, shape in validation:
            B = np.asarray(B)
            R = reconstruct_patches(model, rows, B[np.asarray(rows)], shape)
            errs.append(relative_difference(B, R))
        errors[c] = float(np.mean(errs))
    best = min(errors, key=lambda c: errors[c])
    data = list(training) + list(validation) if refit else list(training)
    return train_patches(U, data, clusters=best, q=q, cluster_dims=cluster_dims, rng=rng), errors
