"""A basis brought to another capture's directions through the continuous angular model.

A common basis is trained on one sampling; a capture measured at other
lights (another dome, another RTI session) needs the basis at its own
directions before sparse reconstruction or projection can use it. Each basis
vector is a function of (light, view) on the training sampling; evaluating
it at the new directions with the weights of :func:`~.evaluate.direction_weights`
(barycentric by default, or the smooth representation of :mod:`.angular`,
chosen by leave-one-out on the basis' own ``U S``) gives ``U' = W U`` (n' x k), and the
thin SVD ``U' diag(S) = Q Sigma R^T`` makes it an orthonormal basis again,
ordered by the energy the training data carry along it.

The training data's coefficient prior moves with it: a training column with
coefficients ``x`` over U is ``U' x`` at the new directions, whose coefficients
over Q are ``Q^T U' x``; so the prior mean becomes ``Q^T U' mean`` and the
variances ``diag((Q^T U') diag(var + mean^2) (Q^T U')^T) - mean'^2``: the
training coefficients' second moments are diagonal over the basis they
trained (``S^2 / m`` for :func:`~linbtf.basis.train_gram`, to the fits'
accuracy for :func:`~linbtf.basis.train`), their covariances are not.
"""

from __future__ import annotations

import numpy as np

from ..basis import Basis, proper_variance
from ..errors import SamplingError
from ..sampling import Sampling
from .evaluate import direction_weights

__all__ = ["transfer_basis"]


def transfer_basis(basis: Basis, sampling: Sampling, *, method: str = "interpolate") -> Basis:
    """The basis evaluated at another sampling's (light, view) pairs, orthonormal again.

    Parameters
    ----------
    basis : Basis
        Trained on ``basis.sampling`` (any channel; the transfer happens in
        that channel's space, e.g. log Y, as every evaluation does).
    sampling : Sampling
        The target directions (n' pairs).
    method : {"interpolate", "smooth", "nearest"}
        The direction scheme (:data:`~.evaluate.METHODS`): ``"interpolate"``
        (default, as for every evaluation) blends the nearest training
        directions and holds the hull's boundary value beyond it;
        ``"smooth"`` extrapolates smoothly there. On the two real captures
        of ``benchmarks/transfer.py`` (target lights inside the training
        hull) the barycentric transfer reconstructed 0.0-0.5 dB better than
        the smooth one, and its MAP stayed within 0.16 dB of Tikhonov where
        the smooth transfer's fell 1.0 dB behind at 11 of 12 psm lights.

    Returns
    -------
    Basis
        On ``sampling``, ``k' = min(k, n')`` orthonormal columns, singular
        values of ``W U diag(S)``, the same channel, colour model and
        materials; ``meta`` gains ``transferred_from`` (the training
        sampling's name), ``transfer_method`` and the moved coefficient prior
        when the basis carries one.

    Raises
    ------
    SamplingError
        ``sampling`` is not a Sampling.
    ShapeError
        An unknown method.

    Examples
    --------
    >>> import numpy as np, linbtf
    >>> from linbtf.render import transfer_basis
    >>> lights = linbtf.sampling.ring_directions([15, 40, 65], [6, 10, 12])
    >>> samp = linbtf.Sampling.tensor(lights, np.array([[0.0, 0.0, 1.0]]))
    >>> U = np.linalg.qr(np.random.default_rng(0).standard_normal((samp.n, 3)))[0]
    >>> basis = linbtf.basis.Basis(U, np.array([3.0, 2.0, 1.0]), samp, channel="Y", color_model="yuv")
    >>> same = transfer_basis(basis, samp, method="interpolate")
    >>> bool(np.allclose(same.U @ same.U.T, U @ U.T, atol=1e-5))
    True
    """
    if not isinstance(sampling, Sampling):
        raise SamplingError(f"transfer_basis needs a target Sampling, got {type(sampling).__name__}")
    rows, w = direction_weights(basis, sampling.light, sampling.view, method=method)
    U = basis.U.astype(np.float64)
    # U' = W U without the dense (n', n) matrix: the weighted rows of each query's slots
    moved = np.einsum("qa,qak->qk", w, U[rows])
    Q, sigma, _ = np.linalg.svd(moved * basis.S.astype(np.float64), full_matrices=False)  # k' = min(k, n')
    meta = {**basis.meta, "transferred_from": basis.sampling.name, "transfer_method": method}
    if basis.meta.get("coefficient_mean") is not None and basis.meta.get("coefficient_var") is not None:
        T = Q.T @ moved  # (k', k): training coefficients over U -> over the new basis
        mean0 = np.asarray(basis.meta["coefficient_mean"], dtype=np.float64)
        second = np.asarray(basis.meta["coefficient_var"], dtype=np.float64) + mean0**2
        mean = T @ mean0
        # over the training eigenbasis the coefficients' second moments are diagonal (S^2 / m), their
        # covariances not: move the second moments, then take the new mean out
        var = proper_variance(np.einsum("ij,j,ij->i", T, second, T) - mean**2)
        meta.update(coefficient_mean=mean.tolist(), coefficient_var=var.tolist())
    else:
        meta.pop("coefficient_mean", None)
        meta.pop("coefficient_var", None)
    return Basis(
        Q,
        sigma,
        sampling,
        channel=basis.channel,
        color_model=basis.color_model,
        materials=list(basis.materials),
        meta=meta,
    )
