"""Materials compared in coefficient space (den Brok et al. 2015, section 3.1; docs/architecture.md section 2.4).

All materials coded over one orthonormal basis U (``X = U^T B``) can be
compared directly at k instead of n dimensions: for projected data the
Euclidean distance is preserved exactly, ``||U x - U y|| = ||x - y||``, and
for the data itself the error is bounded by the projection errors. This
module gives

- :func:`pairwise_distances` between ABRDFs (texels) in coefficient space;
- :func:`material_distance` between materials: the chordal distance of their
  leading coefficient subspaces, or the Frechet distance of their coefficient
  distributions (Gaussian approximation);
- :class:`AbrdfIndex`: exact nearest-neighbour search of ABRDFs across a
  database;
- clustering of texels: :func:`linbtf.linalg.kmeans` on the coefficients;
- :func:`classify`: the kind of an unseen material by the nearest class
  subspace (the class basis with the lowest projection error).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .basis import Basis
from .btf import Btf
from .deprecation import renamed_keyword, warn_renamed
from .errors import ArgumentError, ShapeError

__all__ = [
    "pairwise_distances",
    "chordal_distance",
    "material_distance",
    "material_distances",
    "AbrdfIndex",
    "classify",
]


def pairwise_distances(Xa: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Euclidean distances between the columns of two coefficient matrices.

    Parameters
    ----------
    Xa : ndarray, shape (k, p)
    Xb : ndarray, shape (k, q)

    Returns
    -------
    ndarray, shape (p, q), float64
        ``D[i, j] = ||Xa[:, i] - Xb[:, j]||``, from one GEMM:
        ``||a||^2 + ||b||^2 - 2 a^T b`` (accumulated in float64).
    """
    Xa = np.asarray(Xa, dtype=np.float64)
    Xb = np.asarray(Xb, dtype=np.float64)
    if Xa.ndim != 2 or Xb.ndim != 2 or Xa.shape[0] != Xb.shape[0]:
        raise ShapeError(f"coefficient matrices must be (k, p) and (k, q), got {Xa.shape} and {Xb.shape}")
    d2 = np.sum(Xa**2, axis=0)[:, None] + np.sum(Xb**2, axis=0)[None, :] - 2 * (Xa.T @ Xb)
    return np.sqrt(np.maximum(d2, 0.0))


def _leading_subspace(X: np.ndarray, r: int) -> np.ndarray:
    U, _, _ = np.linalg.svd(np.asarray(X, dtype=np.float64), full_matrices=False)
    return U[:, :r]


def chordal_distance(Qa: np.ndarray, Qb: np.ndarray) -> float:
    """Chordal distance ``sqrt(sum_i sin^2 theta_i)`` between the spans of two orthonormal bases.

    The theta_i are the principal angles (cosines: the singular values of
    ``Qa^T Qb``; Bjorck and Golub 1973): 0 for the same subspace, sqrt(r) for
    orthogonal r-dimensional ones.

    Parameters
    ----------
    Qa, Qb : ndarray, shapes (d, r_a) and (d, r_b)
        Orthonormal columns.

    Returns
    -------
    float
    """
    Qa = np.asarray(Qa, dtype=np.float64)
    Qb = np.asarray(Qb, dtype=np.float64)
    if Qa.ndim != 2 or Qb.ndim != 2 or Qa.shape[0] != Qb.shape[0]:
        raise ShapeError(f"bases must be (d, r_a) and (d, r_b), got {Qa.shape} and {Qb.shape}")
    cos = np.clip(np.linalg.svd(Qa.T @ Qb, compute_uv=False), 0, 1)
    return float(np.sqrt(np.sum(1 - cos**2)))


def material_distance(Xa: np.ndarray, Xb: np.ndarray, *, method: str = "subspace", dims: int = 16) -> float:
    """Distance between two materials given their coefficients over a common basis.

    Parameters
    ----------
    Xa, Xb : ndarray, shape (k, m_a) and (k, m_b)
        Coefficients of the two materials (any texel counts).
    method : {"subspace", "frechet"}
        ``subspace``: chordal distance ``sqrt(sum sin^2 theta_i)`` of the
        principal angles between the two materials' leading ``dims``-dimensional
        coefficient subspaces (0 for the same subspace, sqrt(dims) for
        orthogonal ones); scale-free. ``frechet``: Frechet (2-Wasserstein)
        distance between Gaussians fitted to the two coefficient
        distributions, in the leading ``dims`` coefficients.
    dims : int
        Dimensions compared.
    """
    Xa = np.asarray(Xa, dtype=np.float64)
    Xb = np.asarray(Xb, dtype=np.float64)
    if Xa.shape[0] != Xb.shape[0]:
        raise ShapeError(f"materials coded over different bases: {Xa.shape[0]} vs {Xb.shape[0]} coefficients")
    if method == "subspace":
        r = min(dims, Xa.shape[0], Xa.shape[1], Xb.shape[1])
        return chordal_distance(_leading_subspace(Xa, r), _leading_subspace(Xb, r))
    if method == "frechet":
        import scipy.linalg

        d = min(dims, Xa.shape[0])
        a, b = Xa[:d], Xb[:d]
        mu_a, mu_b = a.mean(axis=1), b.mean(axis=1)
        Ca, Cb = np.cov(a), np.cov(b)
        Ca, Cb = np.atleast_2d(Ca), np.atleast_2d(Cb)
        root = scipy.linalg.sqrtm(Ca @ Cb)
        tr = np.trace(Ca) + np.trace(Cb) - 2 * np.real(np.trace(root))
        return float(np.sqrt(max(np.sum((mu_a - mu_b) ** 2) + tr, 0.0)))
    raise ArgumentError(f"unknown material distance {method!r}; use 'subspace' or 'frechet'")


@dataclass
class AbrdfIndex:
    """Exact nearest-neighbour search of ABRDFs across a database, in coefficient space.

    Parameters
    ----------
    basis : Basis
        The common basis (its leading ``dims`` vectors are used).
    dims : int, optional
        Coefficients per ABRDF (default all of the basis).

    Examples
    --------
    >>> import linbtf
    >>> from linbtf.basis import train
    >>> s = linbtf.sampling.ubo2003()
    >>> wood, leather = (linbtf.synth.material(k, 6, sampling=s, rng=0) for k in ("wood", "leather"))
    >>> basis = train([linbtf.fit(b, 16, channel="logY") for b in (wood, leather)], 16)
    >>> index = AbrdfIndex(basis, dims=8).add(wood, name="wood").add(leather, name="leather")
    >>> dist, material, texel = index.query(basis.project(leather)[:, :3])   # three texels of the leather
    >>> material[:, 0].tolist(), texel[:, 0].tolist()                          # each finds itself
    (['leather', 'leather', 'leather'], [0, 1, 2])
    """

    basis: Basis
    dims: int | None = field(default=None, kw_only=True)
    # State, not parameters (init=False): the coded materials, and built lazily by _matrix() from _X
    # the mean-centred stack, its row norms and the mean.
    _X: list = field(default_factory=list, repr=False, init=False)
    _names: list = field(default_factory=list, init=False)
    _offsets: list = field(default_factory=lambda: [0], repr=False, init=False)
    _stacked: np.ndarray | None = field(default=None, repr=False, init=False)
    _norms: np.ndarray | None = field(default=None, repr=False, init=False)
    _mean: np.ndarray | None = field(default=None, repr=False, init=False)

    def __post_init__(self):
        self.dims = self.basis.k if self.dims is None else min(int(self.dims), self.basis.k)

    def add(self, btf: Btf | np.ndarray, *, name: str | None = None) -> AbrdfIndex:
        """Code a material (a BTF, or its (n, m) matrix in the basis' channel) and add all its texels.

        Parameters
        ----------
        btf : Btf or ndarray, shape (n, m)
        name : str, optional
            The material's name in query results (default the BTF's; required for a matrix).
        """
        if name is None:
            if not isinstance(btf, Btf):
                raise ArgumentError("a material given as a matrix needs a name")
            name = btf.name
        X = self.basis.truncate(self.dims).project(btf)
        self._X.append(np.ascontiguousarray(X.T))  # (m, dims)
        self._names.append(name)
        self._offsets.append(self._offsets[-1] + X.shape[1])
        self._stacked = None
        return self

    @property
    def size(self) -> int:
        return self._offsets[-1]

    def _matrix(self) -> np.ndarray:
        if self._stacked is None:
            if not self._X:
                raise ShapeError("the index is empty; add materials first")
            stacked = np.vstack(self._X)
            # Distances do not change under a common shift; removing the mean (log Y's large
            # constant level) keeps ||a||^2 + ||b||^2 - 2 a.b from cancelling in float32.
            self._mean = stacked.astype(np.float64).mean(axis=0)
            self._stacked = (stacked - self._mean).astype(np.float32)
            self._norms = np.sum(self._stacked.astype(np.float64) ** 2, axis=1)
        return self._stacked

    def query(self, Xq: np.ndarray, top: int = 1, *, block: int = 4096):
        """Nearest database ABRDFs of query coefficient vectors.

        Parameters
        ----------
        Xq : ndarray, shape (dims', q)
            Query coefficients (e.g. ``basis.project(btf)[:, cols]``); only
            the leading ``dims`` rows are used.
        top : int
            Neighbours per query.

        Returns
        -------
        distances : ndarray, shape (q, top)
        materials : ndarray of str, shape (q, top)
        texels : ndarray of int, shape (q, top)
            Column index within that material.
        """
        D = self._matrix()
        Xq = np.asarray(Xq, dtype=np.float32)
        if Xq.ndim != 2 or Xq.shape[0] < self.dims:
            raise ShapeError(f"queries need at least {self.dims} coefficients per column, got {Xq.shape}")
        Q = (Xq[: self.dims].T.astype(np.float64) - self._mean).astype(np.float32)
        top = min(top, self.size)
        # Candidates from a float32 GEMM, then re-ranked with exact float64 distances.
        cand = min(self.size, max(2 * top, top + 8))
        qn = np.sum(Q.astype(np.float64) ** 2, axis=1)
        best_d = np.empty((Q.shape[0], top))
        best_i = np.empty((Q.shape[0], top), dtype=np.int64)
        for q0 in range(0, Q.shape[0], block):
            qs = slice(q0, q0 + block)
            d2 = qn[qs, None] + self._norms[None, :] - 2 * (Q[qs] @ D.T).astype(np.float64)
            idx = np.argpartition(d2, cand - 1, axis=1)[:, :cand]
            exact = np.sum((D[idx].astype(np.float64) - Q[qs, None, :].astype(np.float64)) ** 2, axis=2)
            order = np.argsort(exact, axis=1)[:, :top]
            best_i[qs] = np.take_along_axis(idx, order, axis=1)
            best_d[qs] = np.sqrt(np.take_along_axis(exact, order, axis=1))
        offsets = np.asarray(self._offsets)
        which = np.searchsorted(offsets, best_i, side="right") - 1
        return best_d, np.asarray(self._names, dtype=object)[which], best_i - offsets[which]


def classify(btf: Btf | np.ndarray, class_bases: Mapping[str, Basis], k: int | None = None, **deprecated):
    """The kind of a material by the nearest class subspace.

    Parameters
    ----------
    btf : Btf or ndarray, shape (n, m)
    class_bases : mapping kind -> Basis
    k : int, optional
        Basis vectors used from each class (default: the smallest class
        basis); a class basis with fewer uses all of its own. (Formerly
        ``size``, which still works with a DeprecationWarning.)

    Returns
    -------
    kind : str
        The class whose basis reproduces the material with the lowest
        relative projection error.
    errors : dict[str, float]
        That error for every class.
    """
    k = renamed_keyword(deprecated, "size", "k", k, "classify")
    if not class_bases:
        raise ArgumentError("classify needs at least one class basis")
    k = k or min(b.k for b in class_bases.values())
    errors = {kind: float(b.projection_error(btf, [min(k, b.k)])[0]) for kind, b in class_bases.items()}
    return min(errors, key=errors.get), errors


def material_distances(Xs: Sequence[np.ndarray], *, method: str = "subspace", dims: int = 16) -> np.ndarray:
    """Symmetric matrix of :func:`material_distance` between every pair of materials.

    Parameters
    ----------
    Xs : sequence of ndarray, each (k, m_i)
        The materials' coefficients over one basis.
    method, dims
        As :func:`material_distance`.

    Returns
    -------
    ndarray, shape (len(Xs), len(Xs)), float64
    """
    n = len(Xs)
    D = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            D[i, j] = D[j, i] = material_distance(Xs[i], Xs[j], method=method, dims=dims)
    return D


def __getattr__(name: str):
    # kmeans moved to linbtf.linalg (acquisition shares it); its old import path keeps working.
    if name == "kmeans":
        from .linalg.clustering import kmeans

        warn_renamed("linbtf.similarity.kmeans", "linbtf.linalg.kmeans", stacklevel=3)
        return kmeans
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
