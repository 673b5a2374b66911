"""Sparse acquisition on files: the whole BTF from the images a plan measured, and its errors.

What ``linbtf sparse reconstruct`` calls; the numerics are
:mod:`linbtf.acquisition.sparse`'s (eq. 1 of den Brok et al. 2015, Tikhonov,
MAP, the baselines without a basis).

- :func:`bases_by_channel`: one basis per channel, all on one sampling;
- :func:`reconstruct_from_plan`: the reconstruction from the measured images
  (or from a whole BTF, whose planned rows are kept: a simulated acquisition,
  with the whole BTF kept as the reference);
- :func:`errors_against_reference`: the per-channel relative error and the
  measures of :func:`linbtf.workflows.compare`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..basis import Basis
from ..btf import Btf
from ..errors import ArgumentError, SamplingError

__all__ = [
    "bases_by_channel",
    "reconstruct_from_plan",
    "errors_against_reference",
    "SparseReconstruction",
    "BASIS_METHODS",
]

#: The reconstructions that need a basis (the others are :data:`linbtf.acquisition.sparse.BASELINES`).
BASIS_METHODS = ("pinv", "tikhonov", "map")


def bases_by_channel(bases: Iterable[Basis], *, labels: Iterable[str] | None = None) -> dict[str, Basis]:
    """One basis per channel, keyed by the channel each codes.

    Parameters
    ----------
    bases : iterable of Basis
    labels : iterable of str, optional
        How messages name each basis (e.g. its file); default the channel.

    Raises
    ------
    ArgumentError
        Two bases of one channel.
    SamplingError
        Bases on different samplings.
    """
    bases = list(bases)
    labels = [b.channel for b in bases] if labels is None else list(labels)
    out: dict[str, Basis] = {}
    for b, label in zip(bases, labels):
        if b.channel in out:
            raise ArgumentError(f"two bases for channel {b.channel!r} ({label})")
        out[b.channel] = b
    if not out:
        raise ArgumentError("no basis given")
    first = next(iter(out.values()))
    for ch, b in out.items():
        if b.sampling != first.sampling:
            raise SamplingError(f"the bases of {first.channel!r} and {ch!r} lie on different samplings")
    return out


@dataclass
class SparseReconstruction:
    """What :func:`reconstruct_from_plan` returns.

    Attributes
    ----------
    btf : Btf
        The reconstructed BTF (n angle pairs of the plan's sampling).
    reference : Btf or None
        The whole BTF given as ``measured`` (a simulated acquisition), else None.
    """

    btf: Btf
    reference: Btf | None = None


def reconstruct_from_plan(
    plan, bases: dict[str, Basis], measured: Btf, *, method: str = "map", lam=None, k=None
) -> SparseReconstruction:
    """The whole BTF from the images a plan measures.

    Parameters
    ----------
    plan : linbtf.acquisition.sparse.Plan
    bases : dict channel -> Basis
        One basis per channel (:func:`bases_by_channel`); unused by the baselines.
    measured : Btf
        The planned images (``plan.chosen`` rows), or a whole BTF on the plan's
        sampling, whose planned rows are kept and which is returned as the reference.
    method : str
        ``"pinv"``, ``"tikhonov"``, ``"map"`` (:data:`BASIS_METHODS`) or a baseline of
        :data:`linbtf.acquisition.sparse.BASELINES`.
    lam : float or {"gcv", "lcurve"}, optional
        Tikhonov's lambda (default ``"gcv"``); refused for the other methods.
    k : int or "risk", optional
        ``pinv``: the leading vectors used (default: the plan's).

    Returns
    -------
    SparseReconstruction
    """
    from ..acquisition import sparse as sp

    if lam is not None and method != "tikhonov":
        raise ArgumentError(f"lam applies to method 'tikhonov' only, not {method!r}")
    if k is not None and method != "pinv":
        raise ArgumentError(f"k applies to method 'pinv' only, not {method!r}")
    whole = measured.n == plan.sampling.n and measured.n != plan.chosen
    reference = measured if whole else None
    if whole:
        measured = measured.subset(plan.rows)
    if method in BASIS_METHODS:
        options = {}
        if method == "tikhonov":
            options["lam"] = "gcv" if lam is None else lam
        if method == "pinv":
            # the plain solve on the basis the plan was made for (its kappa is the plan's)
            bases = {ch: b.truncate(min(b.k, plan.k)) for ch, b in bases.items()}
            options["k"] = k
        out = sp.reconstruct_btf(bases, plan.rows, measured, method=method, **options)
    else:
        out = sp.fill_btf(measured, plan.sampling, plan.rows, method=method)
    return SparseReconstruction(out, reference)


def errors_against_reference(reference: Btf, out: Btf):
    """The errors of a reconstruction against the whole BTF, on the channels reconstructed.

    Returns
    -------
    relative_error : dict channel -> float
        :func:`linbtf.linalg.metrics.relative_difference` per channel, in the
        reconstruction's colour model.
    comparison : Comparison
        :func:`linbtf.workflows.compare` of the reference's channels (PSNR, RMSE of log Y, ...).
    """
    from ..linalg.metrics import relative_difference
    from .comparison import compare

    ref = reference.to_color_model(out.color_model) if out.color_model != reference.color_model else reference
    errors = {
        ch: relative_difference(np.asarray(ref.matrix(ch), dtype=np.float64), out.matrix(ch)) for ch in out.channels
    }
    same = Btf(
        ref.data[[ref.channel_index(c) for c in out.channels]],
        ref.sampling,
        ref.shape,
        channels=out.channels,
        color_model=out.color_model,
        name=ref.name,
    )
    return errors, compare(same, out)
