"""A common basis trained from files: in memory for BTF files, out of core for Zarr stores.

What ``linbtf basis train`` runs (den Brok et al. 2015, section 3.2; docs/architecture.md section
2.2): every material is fitted at rank ``rank`` in the colour model the
channel belongs to and the fits are merged (``method="merge"``, the paper's
tree of SVDs), or the exact sum of the Gram matrices is decomposed
(``"gram"``). Zarr stores are read a block at a time
(:func:`linbtf.scale.database.train_basis`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from ..basis import Basis
from ..color import COLOR_MODELS
from ..errors import ArgumentError, ColorError

__all__ = ["train_basis_files", "color_model_of_channel"]


def color_model_of_channel(channel: str, *, color_model: str | None = None) -> str | None:
    """The colour model a basis of ``channel`` is fitted in: ``color_model`` if given, else the model
    that has the channel (``logY`` -> ubo2014, ``Y`` -> yuv, ``R`` -> rgb), else None (custom channels)."""
    if color_model is not None:
        if color_model not in COLOR_MODELS:
            raise ColorError(f"unknown colour model {color_model!r}; choose one of {sorted(COLOR_MODELS)}")
        if channel not in COLOR_MODELS[color_model]:
            raise ColorError(f"colour model {color_model!r} has channels {COLOR_MODELS[color_model]}, not {channel!r}")
        return color_model
    for name in ("ubo2014", "yuv", "rgb"):
        if channel in COLOR_MODELS[name]:
            return name
    return None


def train_basis_files(
    files: Sequence[str | os.PathLike],
    k: int | None = None,
    *,
    rank: int = 512,
    channel: str = "logY",
    color_model: str | None = None,
    method: str = "merge",
    svd_method: str = "auto",
    memory=None,
    workers: int | None = None,
    scheduler: str | None = None,
    name: str | None = None,
    progress: bool = False,
    **deprecated,
) -> Basis:
    """Train a basis of ``k`` vectors from BTF files or from Zarr stores (not a mix).

    Parameters
    ----------
    files : sequence of path-like
        Training materials, all on one sampling.
    k : int
        Basis size (vectors); ``basis_size=`` is its deprecated name.
    rank : int
        Per-material fit rank (merge; capped by each material's size).
    channel : str
        The channel the basis spans (default ``logY``, the paper's).
    color_model : str, optional
        Colour model of the fits; default the one ``channel`` belongs to (so
        ``channel="Y"`` gives a linear-Y basis). Stores are fitted in their
        own model: another one is refused.
    method : {"merge", "gram"}
    svd_method : {"auto", "randomized", "gram", "one-pass"}
        Stores, ``merge``: the out-of-core method of each material's fit
        (:func:`linbtf.scale.outofcore.svd`; ``one-pass`` reads each store
        once, for stores on slow disks or object stores).
    memory, workers, scheduler
        Stores only: memory budget per fit, a local dask cluster of
        ``workers``, or the cluster at ``scheduler``; refused for BTF files.
    name : str, optional
        The basis name (``meta["name"]``).
    progress : bool

    Returns
    -------
    Basis

    Raises
    ------
    ArgumentError, ColorError
        A mix of stores and files, store options for files, a channel or
        colour model that the files do not have.
    """
    from ..deprecation import renamed_keyword
    from ..io.store import BtfStore, is_store

    k = renamed_keyword(deprecated, "basis_size", "k", k, "train_basis_files")
    if k is None:
        raise ArgumentError("train_basis_files needs the basis size k")
    if not files:
        raise ArgumentError("no training files")
    if method not in ("merge", "gram"):
        raise ArgumentError(f"method must be 'merge' or 'gram', got {method!r}")
    name = name or "basis"
    stores = [is_store(f) for f in files]
    if any(stores) and not all(stores):
        raise ArgumentError("give either Zarr stores (trained out of core) or in-memory BTF files, not a mix")
    if all(stores):
        handles = [BtfStore(f) for f in files]
        want = color_model_of_channel(channel, color_model=color_model)
        if any(channel not in h.channels for h in handles):
            # The out-of-core reader streams the stored channels; a store in another colour model (an RGB
            # store for a log Y basis) is converted in memory where it fits the budget, else refused.
            from ..scale.source import memory_budget

            budget = memory_budget(memory)
            big = [h for h in handles if 2 * h.nbytes > budget]
            if big:
                raise ColorError(
                    f"{big[0].path}: holds channels {big[0].channels}, not {channel!r}, and is too "
                    f"large to convert in memory ({big[0].nbytes:,} bytes, budget {budget:,}); "
                    f"convert it to a store in colour model {want!r} first"
                )
            if workers or scheduler:
                raise ArgumentError(
                    "--workers/--scheduler stream the stored channels; these stores do not hold "
                    f"{channel!r} (convert them to colour model {want!r} first)"
                )
            stores = [False] * len(files)
        elif color_model is not None and {h.color_model for h in handles} != {color_model}:
            raise ColorError(
                f"the stores hold colour model {sorted({h.color_model for h in handles})}; they are "
                f"fitted in it (convert them to {color_model!r} first, or leave --color-model out)"
            )
    if all(stores):
        from ..scale.database import train_basis

        common = dict(rank=rank, channel=channel, method=method, svd_method=svd_method, memory=memory, name=name)
        if workers or scheduler:
            from ..scale.distributed import cluster

            with cluster(scheduler=scheduler, workers=workers) as client:
                basis = train_basis(list(files), k, client=client, **common)
        else:
            basis = train_basis(list(files), k, progress=progress, **common)
    else:
        if (workers or scheduler or memory or svd_method != "auto") and not any(is_store(f) for f in files):
            raise ArgumentError(
                "--workers, --scheduler, --memory and --svd-method need Zarr stores (linbtf convert FILE STORE.zarr)"
            )
        from tqdm.auto import tqdm

        from ..basis import train, train_gram
        from ..io.files import read_btf
        from ..model import fit

        btfs = [read_btf(f) for f in tqdm(files, desc="read", unit="file", disable=not progress)]
        model = color_model_of_channel(channel, color_model=color_model)
        if model is None:
            own = {b.color_model for b in btfs}
            if len(own) != 1 or channel not in btfs[0].channels:
                raise ColorError(
                    f"channel {channel!r} is in no colour model and not in every file's channels {btfs[0].channels}"
                )
            model = own.pop()
        if method == "gram":
            basis = train_gram(btfs, k, channel=channel, color_model=model, name=name)
        else:
            models = [
                fit(b, min(rank, b.n, b.m), channel=channel, color_model=model)
                for b in tqdm(btfs, desc="fit", unit="material", disable=not progress)
            ]
            basis = train(models, k, channel=channel, name=name)
    basis.meta["name"] = name
    return basis


def default_name(output: str | os.PathLike) -> str:
    """A basis' name from its output file: the stem (``wood.npz`` -> ``wood``)."""
    return Path(output).stem
