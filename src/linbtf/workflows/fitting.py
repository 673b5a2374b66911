"""A fit of a file as ``linbtf fit`` runs it: in memory or out of core, the colour model chosen or named.

:func:`fit_file` is :func:`linbtf.scale.entry.fit_file` (the plan against the
memory budget, the measured and the estimated errors) with ``color_model="auto"``:
the colour model whose fit predicts held-out directions best
(:func:`linbtf.workflows.evaluate.choose_color_model`), which needs the layer
of the held-out evaluation and so lives here; and, in memory, the smooth
angular model's choice made on the data (:func:`linbtf.render.record_smooth_choice`). :func:`truncations` gives the
models and errors of several ranks from one fit (``linbtf fit --rank 8,16,32``).
"""

from __future__ import annotations

from ..scale.entry import FitReport
from ..scale.entry import fit_file as _fit_planned

__all__ = ["fit_file", "truncations", "FitReport"]


def fit_file(path, rank: int, *, color_model: str = "ubo2014", method: str = "auto", **options) -> FitReport:
    """Fit ``path`` (a BTF file, a Zarr store, a ``.btf``) at ``rank``, where it fits the memory budget.

    Parameters
    ----------
    path : path
    rank : int
        Components per channel.
    color_model : {"ubo2014", "rgb", "yuv", "auto"}
        ``auto``: each candidate fitted on held-out splits, the least mean
        relative error in linear RGB wins (in memory only; the record is in
        ``model.meta["color_model_choice"]`` and :attr:`FitReport.color_model_choice`).
    method : str
        SVD method (:func:`linbtf.fit`, :func:`linbtf.scale.outofcore.svd`), also of the choice's fits.
    **options
        ``memory``, ``out_of_core``, ``channel``, ``backend``, ``progress``, ``client``,
        ``checkpoint``, ``checkpoint_seconds``, ``encoding``: as
        :func:`linbtf.scale.entry.fit_file`.

    Returns
    -------
    FitReport
        Unpacks as ``model, plan, errors``.

    Examples
    --------
    >>> import linbtf, tempfile, pathlib
    >>> from linbtf.workflows.fitting import fit_file
    >>> btf = linbtf.synth.material("wood", 6, sampling=linbtf.sampling.ubo2003(), rng=1)
    >>> path = linbtf.io.write(pathlib.Path(tempfile.mkdtemp()) / "wood.npz", btf)
    >>> report = fit_file(path, 8, memory="1G")
    >>> report.plan.out_of_core, sorted(report.errors["measured"]) == sorted(report.model.channels)
    (False, True)
    """
    from ..render import record_smooth_choice

    options.setdefault("annotate", record_smooth_choice)  # in memory: the smoother the data choose
    if color_model != "auto":
        return _fit_planned(path, rank, color_model=color_model, method=method, **options)
    from .evaluate import choose_color_model

    def chooser(btf, k):
        return choose_color_model(btf, k, fit_method=method)

    return _fit_planned(path, rank, color_model=chooser, method=method, **options)


def truncations(model, ranks) -> dict:
    """The model's truncations to each of ``ranks`` with their errors, from one fit at the largest.

    Parameters
    ----------
    model : LinearModel
        A fit at the largest of ``ranks`` or more.
    ranks : iterable of int or of per-channel tuples
        Each as :meth:`~linbtf.model.LinearModel.truncate` takes it: ``8`` (every channel) or
        ``(21, 1, 1)`` (each channel its own, in channel order).

    Returns
    -------
    dict
        ``{k: (truncated LinearModel, {channel: relative error})}`` keyed by the entries of
        ``ranks``; the error of each channel's truncation from its singular values and
        ``||B||^2`` (:meth:`~linbtf.model.ChannelModel.error_curve`): exact for the truncated
        SVD of the fitted data.
    """
    out = {}
    for k in ranks:
        cut = model.truncate(k)
        errors = {ch: float(model.channels[ch].error_curve()[c.rank]) for ch, c in cut.channels.items()}
        out[k if isinstance(k, tuple) else int(k)] = (cut, errors)
    return out
