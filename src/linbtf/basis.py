"""Common ABRDF bases shared by classes of materials or a whole database.

The heart of the paper (den Brok et al. 2015, section 3; docs/architecture.md sections
2.2-2.4). A :class:`Basis` is an orthonormal set of ABRDFs U (n x k) over one
sampling and one channel (the paper: log Y). It is trained from per-material
fits ``B_i ~ U_i S_i V_i^T``:

- :func:`train` takes the leading left singular vectors of the materials'
  ``[U_1 S_1, U_2 S_2, ...]`` side by side (each material weighted by its own
  singular values), merged in a tree of bounded width when there are many;
  since ``[U_i S_i V_i^T]_i = [U_i S_i]_i diag(V_i^T)`` with orthonormal V_i,
  this is exactly the basis of the stacked rank-r fits;
- :func:`train_gram` is the exact alternative from the sum of Gram matrices
  ``sum_i B_i B_i^T`` (float64), when n x n fits in memory.

A material is coded over a basis as ``X = U^T B`` (:meth:`Basis.project`);
its own SVD follows from the small SVD of X without touching B again
(:meth:`Basis.refactor`): ``B ~ (U U_X) S_X V_X^T``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from .btf import Btf
from .color import COLOR_MODELS
from .errors import ArgumentError, ColorError, RankError, ShapeError
from .linalg import check_rank, truncated_svd
from .linalg.kernels import column_blocks
from .model import ChannelModel, LinearModel
from .sampling import Sampling

__all__ = ["Basis", "train", "train_gram", "merge", "projection_errors", "proper_variance"]


@dataclass(eq=False)
class Basis:
    """An orthonormal ABRDF basis over a sampling.

    Parameters
    ----------
    U : ndarray, shape (n, k), float32
        Orthonormal columns, most important first.
    S : ndarray, shape (k,), float32
        Singular values of the training data along each column (weights);
        float32, as :attr:`linbtf.model.ChannelModel.S`.
    sampling : Sampling
    channel : str
        The channel the basis models (e.g. ``"logY"``). This and the
        parameters after it are keyword-only.
    color_model : str
        Colour model of that channel: a name of
        :data:`linbtf.color.COLOR_MODELS` that has ``channel``, or ``custom``.
    materials : list of str
        Names of the training materials.
    meta : dict

    Raises
    ------
    ShapeError
        U and S do not fit (n, k) and (k,), or n is not the sampling's.
    ColorError
        An unknown colour model, or a channel it does not have.
    """

    U: np.ndarray
    S: np.ndarray
    sampling: Sampling
    _: KW_ONLY  # the options after the data (U, S) and its sampling are keywords
    channel: str = "logY"
    color_model: str = "ubo2014"
    materials: list[str] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.U = np.ascontiguousarray(self.U, dtype=np.float32)
        self.S = np.ascontiguousarray(self.S, dtype=np.float32)
        if self.U.ndim != 2 or self.S.shape != (self.U.shape[1],):
            raise ShapeError(f"basis U {self.U.shape} and S {self.S.shape} do not fit (n, k) and (k,)")
        if self.U.shape[0] != self.sampling.n:
            raise ShapeError(f"basis has {self.U.shape[0]} rows for {self.sampling.n} angle pairs")
        if self.color_model != "custom":
            if self.color_model not in COLOR_MODELS:
                raise ColorError(
                    f"unknown colour model {self.color_model!r}; known: {sorted(COLOR_MODELS)} or 'custom'"
                )
            if self.channel not in COLOR_MODELS[self.color_model]:
                raise ColorError(
                    f"colour model {self.color_model!r} has no channel {self.channel!r}; "
                    f"it has {COLOR_MODELS[self.color_model]}"
                )

    @property
    def k(self) -> int:
        return self.U.shape[1]

    def __repr__(self) -> str:
        return f"Basis(k={self.k}, n={self.U.shape[0]}, channel={self.channel!r}, materials={len(self.materials)})"

    def truncate(self, k: int) -> Basis:
        """The leading ``k`` basis vectors."""
        k = check_rank(k, self.U.shape, name="k")
        return Basis(
            self.U[:, :k],
            self.S[:k],
            self.sampling,
            channel=self.channel,
            color_model=self.color_model,
            materials=list(self.materials),
            meta=dict(self.meta),
        )

    def matrix(self, btf: Btf | np.ndarray) -> np.ndarray:
        """The (n, m) matrix of ``btf`` in this basis' channel (a matrix passes through)."""
        if isinstance(btf, Btf):
            if btf.n != self.U.shape[0]:
                raise ShapeError(f"BTF {btf.name!r} has {btf.n} angle pairs; the basis {self.U.shape[0]}")
            return btf.in_color_model(self.color_model).matrix(self.channel)
        B = np.asarray(btf)
        if B.ndim != 2 or B.shape[0] != self.U.shape[0]:
            raise ShapeError(f"matrix of shape {B.shape} does not fit a basis with {self.U.shape[0]} rows")
        return B

    def project(self, btf: Btf | np.ndarray, *, backend: str = "numpy") -> np.ndarray:
        """Coefficients ``X = U^T B``, shape (k, m), float32.

        ``backend``: where the product runs (:func:`linbtf.linalg.backends.operand`:
        ``numpy``, ``torch``, ``torch-cuda`` or ``auto``).
        """
        from .linalg.backends import operand

        B = self.matrix(btf)
        return operand(B, backend=backend, l=self.k).left(self.U).T.astype(np.float32, copy=False)

    def reconstruct(self, X: np.ndarray) -> np.ndarray:
        """``U X``: the (n, m) matrix coded by coefficients X (k' <= k rows use the leading vectors)."""
        X = self._coefficients(X)
        return self.U[:, : X.shape[0]] @ X

    def _coefficients(self, X) -> np.ndarray:
        """X as a (k', m) array, k' <= k; a `ShapeError` otherwise."""
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[0] > self.k:
            raise ShapeError(f"coefficients of shape {X.shape} do not fit a basis of {self.k} vectors")
        return X

    def projection_error(self, btf: Btf | np.ndarray, sizes: Sequence[int] | None = None):
        """Relative projection error ``||B - U_k U_k^T B|| / ||B||`` for basis sizes k.

        All sizes come from one product ``U^T B``: with orthonormal U,
        ``||B - U_k U_k^T B||^2 = ||B||^2 - sum_{i<=k} ||row_i(U^T B)||^2``.

        Parameters
        ----------
        sizes : sequence of int, optional
            Basis sizes (default: every size 1..k).

        Returns
        -------
        ndarray, shape (len(sizes),)
        """
        return projection_errors(self.U, self.matrix(btf), sizes)

    def refactor(self, X: np.ndarray, rank: int | None = None, *, norm2: float = float("nan")) -> ChannelModel:
        """The truncated SVD of a projected BTF from its coefficients alone.

        With ``X = U_X S_X V_X^T`` (the SVD of the small k x m matrix),
        ``B ~ (U U_X) S_X V_X^T`` is a truncated SVD of the projection of B
        onto span U (den Brok et al. 2015, section 3.3), truncatable further.

        Parameters
        ----------
        X : ndarray, shape (k, m)
        rank : int, optional
            Components kept (default all min(k, m)).
        norm2 : float
            ``||B||^2`` if known, for errors without the data.

        Returns
        -------
        ChannelModel
            U (n, rank), S (rank,) float32, V (m, rank).

        Raises
        ------
        ShapeError
            X has more rows than the basis has vectors.
        RankError
            ``rank`` outside [1, min(k, m)].
        """
        X = self._coefficients(X).astype(np.float32, copy=False)
        r = min(X.shape) if rank is None else check_rank(rank, X.shape, name="rank")
        Ux, Sx, Vx = truncated_svd(X, min(X.shape), method="exact")
        return ChannelModel(self.U[:, : X.shape[0]] @ Ux[:, :r], Sx[:r], Vx[:, :r], norm2=norm2)

    def project_model(self, btf: Btf, *, rank: int | None = None, name: str | None = None) -> LinearModel:
        """The model of a BTF coded over this basis: its projection, re-factorised.

        See docs/architecture.md section 2.3 (projection and re-factorisation).

        ``X = U^T B`` (:meth:`project`), then the truncated SVD of the
        projection from X alone (:meth:`refactor`), ``||B||^2`` kept so that the
        model knows its errors.

        Parameters
        ----------
        btf : Btf
            On the basis' sampling.
        rank : int, optional
            Components of the model (default: all min(k, m)).
        name : str, optional
            The basis' name in the model's ``meta["projected_on"]`` (default ``meta["name"]``).

        Returns
        -------
        LinearModel
            One channel (the basis'), in the basis' colour model; ``meta`` ``projected_on`` and
            ``basis_size`` (k).
        """
        X = self.project(btf)
        norm2 = float(np.sum(self.matrix(btf).astype(np.float64) ** 2))
        cm = self.refactor(X, rank, norm2=norm2)
        return LinearModel(
            {self.channel: cm},
            sampling=btf.sampling,
            shape=btf.shape,
            color_model=self.color_model,
            name=btf.name,
            meta={"projected_on": name or self.meta.get("name", ""), "basis_size": self.k},
        )


def projection_errors(U: np.ndarray, B: np.ndarray, sizes: Sequence[int] | None = None) -> np.ndarray:
    """Relative error of projecting B onto the leading k columns of orthonormal U, for each k.

    Parameters
    ----------
    U : ndarray, shape (n, K)
    B : ndarray, shape (n, m)
    sizes : sequence of int, optional
        Values of k in [0, K] (default 1..K).
    """
    K = U.shape[1]
    sizes = np.arange(1, K + 1) if sizes is None else np.asarray(list(sizes), dtype=int)
    if sizes.size and (sizes.min() < 0 or sizes.max() > K):
        raise ShapeError(f"basis sizes must lie in [0, {K}], got {sizes.min()}..{sizes.max()}")
    captured = np.zeros(K)
    norm2 = 0.0
    # float64 throughout: the error is a difference of energies, and BTF errors of 1e-3 relative
    # leave only 1e-6 of ||B||^2 to resolve, below float32's reach.
    U64 = np.asarray(U, dtype=np.float64)
    for cols in column_blocks(*B.shape):
        b = np.asarray(B[:, cols], dtype=np.float64)
        x = b.T @ U64  # (block, K) = (U^T b)^T
        captured += np.einsum("ij,ij->j", x, x)
        norm2 += float(b.ravel() @ b.ravel())
    cum = np.concatenate([[0.0], np.cumsum(captured)])
    return np.sqrt(np.maximum(norm2 - cum[sizes], 0.0) / norm2)


def _weighted_factors(models: Iterable, channel: str) -> tuple[list[np.ndarray], list[str], Sampling]:
    parts, names, sampling = [], [], None
    for i, m in enumerate(models):
        if isinstance(m, LinearModel):
            cm, name, samp = m[channel], m.name, m.sampling
        elif isinstance(m, ChannelModel):
            cm, name, samp = m, f"material-{i}", None
        else:
            raise ArgumentError(f"train needs fitted models (LinearModel or ChannelModel), got {type(m).__name__}")
        if sampling is None:
            sampling = samp
        elif samp is not None and samp.n != sampling.n:
            raise ShapeError(f"model {name!r} has {samp.n} angle pairs, the others {sampling.n}")
        parts.append(cm.U * cm.S)
        names.append(name)
    if not parts:
        raise ArgumentError("train needs at least one fitted material")
    n = parts[0].shape[0]
    for name, p in zip(names, parts):
        if p.shape[0] != n:
            raise ShapeError(f"model {name!r} has {p.shape[0]} rows, the first {n}")
    return parts, names, sampling


def merge(
    parts: Sequence,
    k: int,
    *,
    width: int | None = None,
    rng=0,
    submit=None,
    rows: int | None = None,
    columns: Sequence[int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Leading ``k`` left singular vectors of ``[A_1, A_2, ...]``, merged in a tree.

    Each leaf is a weighted factor ``A_i = U_i S_i`` (n x r_i). Neighbouring
    nodes are concatenated and re-factorised; a node is truncated to ``width``
    columns (default: k) whenever it grows beyond it. Without truncation
    (``width`` >= total columns) the result is the exact SVD of the stacked
    matrix; with it, each truncation adds at most its discarded singular
    values to the error (bounded in the tests).

    Parameters
    ----------
    parts : sequence of ndarray, each (n, r_i), or of futures of them
        Futures (e.g. ``distributed`` futures of per-material fits) with
        ``submit``; then ``rows`` and ``columns`` give their shapes.
    k : int
        Basis size.
    width : int, optional
        Columns a node may keep; at least k.
    rng : numpy.random.Generator or int
        Seed of the randomized SVDs (default 0: reproducible); an integer
        with ``submit`` (each node draws from it, wherever it runs).
    submit : callable, optional
        ``submit(fn, *args)`` runs a node somewhere and returns a future with
        ``.result()`` (``distributed.Client.submit``): each node of the tree
        is then a task, fed by its children's futures, and the nodes of one
        level run side by side. The tree, and so every number, is the one
        computed in this process without ``submit``.
    rows, columns : optional
        n and the r_i of ``parts`` where they are futures.

    Returns
    -------
    U : ndarray, shape (n, k), float32
    S : ndarray, shape (k,), float32

    Raises
    ------
    RankError
        k outside [1, min(n, total columns)].
    """
    cols = [int(c) for c in columns] if columns is not None else [p.shape[1] for p in parts]
    n = int(rows) if rows is not None else parts[0].shape[0]
    total = sum(cols)
    if isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k > min(n, total) >= 1:
        raise RankError(
            f"a basis of {k} vectors needs at least {k} training columns and rows; have {total} columns and {n} rows"
        )
    k = check_rank(k, (n, total), name="k")
    width = max(k, width or k)
    if submit is None:  # in this process: each node computed as it is reached
        nodes = [np.asarray(p, dtype=np.float32) for p in parts]

        def submit(fn, *args):
            return fn(*args)

        def result(node):
            return node
    else:
        if not isinstance(rng, (int, np.integer)) or isinstance(rng, bool):
            raise ArgumentError(f"a merge through submit= needs an integer seed rng, got {type(rng).__name__}")
        nodes = list(parts)

        def result(node):
            return node.result()

    # Group neighbours while the group fits the width (always at least two nodes per group).
    while len(nodes) > 1 and sum(cols) > 2 * width:
        nodes = [
            nodes[i] if i + 1 == len(nodes) and cols[i] <= width else submit(_merge_node, width, rng, *nodes[i : i + 2])
            for i in range(0, len(nodes), 2)
        ]
        cols = [min(width, sum(cols[i : i + 2])) for i in range(0, len(cols), 2)]
    U, S = result(submit(_merge_root, k, rng, *nodes))
    return U, S


def _merge_node(width: int, rng, *group) -> np.ndarray:
    """One inner node of :func:`merge`: its children side by side, truncated to ``width`` columns if wider."""
    stacked = np.hstack(group) if len(group) > 1 else np.asarray(group[0], dtype=np.float32)
    if stacked.shape[1] > width:
        U, S, _ = truncated_svd(stacked, width, rng=rng)
        stacked = U * S
    return stacked


def _merge_root(k: int, rng, *nodes) -> tuple[np.ndarray, np.ndarray]:
    """The root of :func:`merge`: the leading k left singular vectors of its children side by side."""
    stacked = np.hstack(nodes) if len(nodes) > 1 else np.asarray(nodes[0], dtype=np.float32)
    U, S, _ = truncated_svd(stacked, min(k, *stacked.shape), rng=rng)
    return U, S.astype(np.float32)


def train(
    models: Sequence, k: int, *, channel: str = "logY", width: int | None = None, rng=0, name: str = "basis"
) -> Basis:
    """A common basis from per-material fits: the leading left singular vectors of [U_i S_i].

    Parameters
    ----------
    models : sequence of LinearModel (or ChannelModel)
        Per-material fits (the paper: rank 512) on one sampling.
    k : int
        Basis size.
    channel : str
        Channel of the LinearModels to use.
    width : int, optional
        Tree-merge width (see :func:`merge`; default max(k, 2048)).
    rng : numpy.random.Generator or int
        Seed of the randomized merges (default 0: reproducible).
    name : str
        Recorded in ``meta["name"]``.

    Returns
    -------
    Basis
        Over the models' sampling, in their colour model (``custom`` for
        bare ChannelModels), with ``meta["ranks"]`` of the training fits and
        the training data's coefficient prior (``meta["coefficient_mean"]``,
        ``["coefficient_var"]``, through the fits), which
        :func:`~linbtf.acquisition.sparse.reconstruct` uses.

    Raises
    ------
    ShapeError
        No model, models on different samplings, ChannelModels alone (no
        sampling), or more vectors than training columns or rows.
    """
    models = list(models)
    parts, names, sampling = _weighted_factors(models, channel)
    if sampling is None:
        raise ArgumentError("train needs LinearModels (which carry their sampling)")
    U, S = merge(parts, k, width=width or max(k, 2048), rng=rng)
    color_model = models[0].color_model if isinstance(models[0], LinearModel) else "custom"
    # The training columns' sum through each fit, U_i S_i (V_i^T 1): the prior mean without the data
    fits = [m[channel] if isinstance(m, LinearModel) else m for m in models]
    column_sum = sum(cm.U.astype(np.float64) @ (cm.S * cm.V.sum(axis=0, dtype=np.float64)) for cm in fits)
    count = sum(cm.V.shape[0] for cm in fits)
    return Basis(
        U,
        S,
        sampling,
        channel=channel,
        color_model=color_model,
        materials=names,
        meta={
            "name": name,
            "method": "merge",
            "ranks": [p.shape[1] for p in parts],
            **_training_prior(U, S, column_sum, count),
        },
    )


def _training_prior(U: np.ndarray, S: np.ndarray, column_sum: np.ndarray, count: int) -> dict:
    """The training data's coefficient prior over a basis from its column sum and its spectrum.

    With ``X = U^T B`` over the m training columns, the mean is ``U^T (B 1) / m``
    and the second moments ``diag(U^T B B^T U) / m = S^2 / m`` (S the basis'
    singular values, exact for the Gram basis and to the fits' accuracy for
    a merge), so the variance is ``S^2 / m - mean^2``: what
    :func:`linbtf.acquisition.sparse.coefficient_prior` computes from the data
    itself, without another pass. Recorded in ``meta`` for
    :func:`~linbtf.acquisition.sparse.reconstruct`.
    """
    mean = U.astype(np.float64).T @ column_sum / count
    var = proper_variance(np.asarray(S, np.float64) ** 2 / count - mean**2)
    return {"coefficient_mean": mean.tolist(), "coefficient_var": var.tolist()}


def proper_variance(var: np.ndarray) -> np.ndarray:
    """Coefficient variances made a proper prior: clipped at 0 and at least ``1e-12`` of the largest.

    A direction no training column varies along (or one that rounding made
    slightly negative) still gets a tiny positive variance, so the regularised
    solves can divide by it. The one rule of :func:`train`, :func:`train_gram`,
    :func:`~linbtf.acquisition.sparse.coefficient_prior` and
    :func:`~linbtf.render.transfer_basis`.

    Parameters
    ----------
    var : ndarray, shape (k,)

    Returns
    -------
    ndarray, shape (k,), float64
    """
    var = np.maximum(np.asarray(var, dtype=np.float64), 0.0)
    return np.maximum(var, max(float(var.max()), np.finfo(float).tiny) * 1e-12)


def train_gram(
    btfs: Iterable[Btf], k: int, *, channel: str = "logY", color_model: str = "ubo2014", name: str = "basis"
) -> Basis:
    """The exact basis of a set of BTFs: eigenvectors of ``sum_i B_i B_i^T`` (float64).

    One pass over each BTF (streamed: the iterable may render or read them one
    at a time); needs an n x n float64 matrix (n = 26,136: 5.5 GB). The
    singular values are the square roots of the k largest eigenvalues.

    Parameters
    ----------
    btfs : iterable of Btf
        The training materials, all on one sampling (consumed once).
    k : int
        Basis size, in [1, n].
    channel : str
        The channel trained on, after conversion to ``color_model``.
    color_model : str
        The channel space (``custom``: the BTFs' channels as they are).
    name : str
        Recorded in ``meta["name"]``.

    Returns
    -------
    Basis
        U (n, k) from :func:`linbtf.linalg.top_eigh`, S the square roots of
        the eigenvalues, and in ``meta`` the training data's coefficient
        prior (``coefficient_mean``, ``coefficient_var``), which
        :func:`~linbtf.acquisition.sparse.reconstruct` uses.

    Raises
    ------
    ShapeError
        No BTF, BTFs on different numbers of angle pairs, or k outside [1, n].
    """
    from .linalg.kernels import gram_rows, top_eigh

    G = None
    names, sampling = [], None
    column_sum, count = 0.0, 0
    for btf in btfs:
        B = btf.in_color_model(color_model).matrix(channel)
        g = gram_rows(B)
        column_sum = column_sum + B.sum(axis=1, dtype=np.float64)
        count += B.shape[1]
        if G is None:
            G, sampling = g, btf.sampling
        elif g.shape != G.shape:
            raise ShapeError(f"BTF {btf.name!r} has {btf.n} angle pairs, the others {G.shape[0]}")
        else:
            G += g
        names.append(btf.name)
    if G is None:
        raise ArgumentError("train_gram needs at least one BTF")
    k = check_rank(k, G.shape, name="k")
    w, U = top_eigh(G, k, overwrite=True)
    S = np.sqrt(w)
    return Basis(
        U,
        S,
        sampling,
        channel=channel,
        color_model=color_model,
        materials=names,
        meta={"name": name, "method": "gram", **_training_prior(U, S, column_sum, count)},
    )
