"""k-means clustering of columns (texels by their coefficients, patches by their lead vectors).

Shared by :mod:`linbtf.similarity` (clustering the texels of materials coded
over a common basis) and :mod:`linbtf.acquisition.sparse` (clustering
patches before a basis is fitted to each cluster); a thin layer over SciPy's
``kmeans2`` with the k-means++ start [1]_ and linbtf's conventions: columns
are the points, results are reproducible by default.

References
----------
.. [1] Arthur, Vassilvitskii, "k-means++: the advantages of careful seeding",
   SODA 2007.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError
from ..rng import as_generator

__all__ = ["kmeans"]


def kmeans(X: np.ndarray, n_clusters: int, *, rng=0, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """k-means clustering of the columns of X (k-means++ start).

    Parameters
    ----------
    X : ndarray, shape (k, m)
        One point per column (e.g. a texel's k coefficients).
    n_clusters : int
        In [1, m].
    rng : numpy.random.Generator or int
        Seed of the k-means++ start; the default 0 makes the result
        reproducible.
    iterations : int
        Lloyd iterations.

    Returns
    -------
    centroids : ndarray, shape (k, n_clusters), float64
    labels : ndarray of int, shape (m,)
        The cluster of each column.

    Raises
    ------
    ShapeError
        X is not 2-D, or ``n_clusters`` is outside [1, m].
    """
    from scipy.cluster.vq import kmeans2

    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or not 1 <= n_clusters <= X.shape[1]:
        raise ShapeError(
            f"cannot make {n_clusters} clusters of {X.shape[1] if X.ndim == 2 else '?'} columns "
            f"(X must be (k, m), got shape {X.shape})"
        )
    gen = as_generator(rng)
    centroids, labels = kmeans2(X.T, n_clusters, iter=iterations, minit="++", seed=gen)
    return centroids.T, labels
