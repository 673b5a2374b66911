"""Per-material fits and common-basis training over a database of stores, on one machine or a cluster.

:func:`fit_store` fits every channel of one BTF store out of core (or on a
cluster); :func:`train_basis` trains a class or global basis (docs/architecture.md section 2.2)
from many stores without holding more than one block of any of them:

``method="merge"``
    rank-r factors U_i S_i of each material (out-of-core SVD with
    ``factors="US"``, one material per worker on a cluster: a map), merged
    pairwise in a tree (:func:`linbtf.basis.merge` at every node; on a cluster
    each node is a task);
``method="gram"``
    the exact basis: eigenvectors of sum_i B_i B_i^T, each term one streamed
    pass, summed in a tree on a cluster.
"""

from __future__ import annotations

import functools
import operator
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..basis import Basis, merge
from ..errors import ArgumentError, ShapeError
from ..io.store import BtfStore
from ..linalg.kernels import top_eigh
from ..model import ChannelModel, LinearModel, inherited_meta
from ..rng import DEFAULT_SEED
from . import outofcore

__all__ = ["fit_store", "train_basis"]


def _open(store) -> BtfStore:
    return store if isinstance(store, BtfStore) else BtfStore(store)


def check_cluster_backend(backend: str) -> None:
    """A cluster fit runs numpy on its workers: any other backend is refused (before a cluster starts)."""
    if backend != "numpy":
        from ..errors import BackendError

        raise BackendError(
            f"backend {backend!r}: a cluster fit runs numpy on its workers; use backend='numpy' or fit locally"
        )


def fit_store(
    store,
    rank: int,
    *,
    channels=None,
    color_model: str | None = "ubo2014",
    method: str = "auto",
    memory=None,
    client=None,
    rng=DEFAULT_SEED,
    checkpoint=None,
    checkpoint_seconds: float = 30.0,
    progress: bool = True,
    backend: str = "numpy",
):
    """A :class:`~linbtf.model.LinearModel` of a BTF store or .btf file, channel by channel, in bounded memory.

    Parameters
    ----------
    store : BtfStore, UboFile or path
        A store, or a ``.btf`` file decoded lazily block by block (local runs).
    rank : int
        Components per channel, in [1, min(n, m)] (the rank rule of
        :func:`linbtf.linalg.kernels.check_rank`).
    channels : sequence of str, optional
        Default: every channel of ``color_model``.
    color_model : str or None
        Colour model of the fit, as :func:`linbtf.fit` (default the paper's
        ``"ubo2014"``: log Y, U/Y, V/Y; each block is converted as it is
        read); None fits the stored channels as they are. A store of custom
        channels is fitted as it is.
    method, memory, rng
        As :func:`linbtf.scale.outofcore.svd`.
    client : distributed.Client, optional
        Run the fit on this cluster instead of in this process: with
        ``method="one-pass"`` every channel from one read of each chunk
        (:func:`linbtf.scale.channels.svd_channels`), else each channel's SVD
        in turn, each reading the store.
    checkpoint : path, optional
        Folder for resumable state (one subfolder per channel; local runs only).
    checkpoint_seconds : float
        Least time between checkpoint writes.
    backend : {"numpy", "torch", "torch-cuda", "auto"}
        Array backend of the block products (local runs;
        :func:`linbtf.scale.outofcore.svd`).

    Returns
    -------
    LinearModel
        As :func:`linbtf.fit` returns it; its ``infos`` maps each channel to
        the :class:`~linbtf.scale.outofcore.OutOfCoreInfo` of its SVD
        (passes, bytes read, throughput) and ``meta["method"]`` names the
        method of each.
    """
    from ..color import COLOR_MODELS
    from .source import as_source

    if client is not None:
        check_cluster_backend(backend)
    st = _open_data(store)
    stored_model, stored_channels, name, meta = _described(st)
    # the rank is checked once, where the path leads: outofcore.prepare (or fit_channels before measuring)
    model_name = stored_model if color_model is None or stored_model == "custom" else color_model
    names = stored_channels if model_name == stored_model else COLOR_MODELS[model_name]
    chans: dict = {}
    infos: dict = {}
    joint, auto = None, None
    if client is not None and not isinstance(st, BtfStore):
        raise ShapeError(
            f"{st.path}: a cluster reads Zarr stores; convert the file first (linbtf convert FILE STORE.zarr)"
        )
    if client is not None and method == "one-pass":
        from .channels import svd_channels  # every channel from one read of each chunk, on the cluster

        joint = svd_channels(st, rank, channels=channels or names, color_model=model_name, memory=memory, client=client)
    elif client is None and checkpoint is None and backend == "numpy" and method in ("auto", "one-pass"):
        from .channels import fit_channels  # one read of every channel where one-pass is asked for or wins

        joint, method, auto = fit_channels(
            st, rank, channels or names, color_model=model_name, method=method, memory=memory, progress=progress
        )
    for ch in channels or names:
        if joint is not None:
            res = joint[ch]
        elif client is not None:
            from .distributed import svd as dsvd

            res = dsvd(client, st, rank, method=method, channel=ch, color_model=model_name, memory=memory, rng=rng)
        else:
            sub = None if checkpoint is None else Path(checkpoint) / ch.replace("/", "_")
            src = as_source(st, ch, color_model=model_name)
            res = outofcore.svd(
                src,
                rank,
                method=method,
                memory=memory,
                rng=rng,
                checkpoint=sub,
                checkpoint_seconds=checkpoint_seconds,
                progress=progress,
                backend=backend,
            )
        if auto is not None and joint is None:  # the multi-pass method that auto measured and chose
            res.info.reason, res.info.auto = auto["reason"], auto
            res.info.bytes_read += auto.get("sample_bytes", 0) if not infos else 0
        chans[ch] = ChannelModel(res.U, res.S, res.V, norm2=res.info.norm2)
        infos[ch] = res.info
    meta = inherited_meta(meta)  # an earlier fit's entries in the store's meta (a reconstruction's) are not this one's
    return LinearModel(
        chans,
        sampling=st.sampling,
        shape=st.shape,
        color_model=model_name,
        name=name,
        meta=dict(meta, fitted_out_of_core=True, method={ch: i.method for ch, i in infos.items()}, rank=int(rank)),
        infos=infos,
    )


def _open_data(obj):
    """A BtfStore or a lazily read .btf file (UboFile) from a path or an open one."""
    from ..io.ubo import UboFile, is_ubo, open_btf

    if isinstance(obj, (BtfStore, UboFile)):
        return obj
    if is_ubo(obj):
        return open_btf(obj)
    return BtfStore(obj)


def _described(st) -> tuple[str, tuple, str, dict]:
    """Colour model and channels of the stored values, name and meta, for a store or a .btf file."""
    if isinstance(st, BtfStore):
        return st.color_model, st.channels, st.name, dict(st.meta)
    from ..color import COLOR_MODELS

    full = st.stored_color_model is not None and tuple(st.channel_names) == COLOR_MODELS[st.stored_color_model]
    model = st.stored_color_model if full else ("rgb" if st.decodable else "custom")
    channels = COLOR_MODELS[model] if model != "custom" else tuple(st.channel_names)
    return model, channels, Path(st.path).stem, {"source": str(st.path)}


def _us_factor(path: str, rank: int, channel, method: str, memory, rng: int, checkpoint=None) -> tuple[str, np.ndarray]:
    """One material's weighted factor U S (n x r): a map task on a worker, or a local step.

    ``checkpoint`` keeps an unfinished fit's state; the one-pass method has none (a rerun reads the
    material once again), so its fits are kept only once finished (:func:`_cached`)."""
    st = BtfStore(path)
    r = min(rank, st.n, st.m)
    U, S, _ = outofcore.svd(
        st,
        r,
        method=method,
        channel=channel,
        memory=memory,
        rng=rng,
        factors="US",
        progress=False,
        checkpoint=None if method == "one-pass" else checkpoint,
    )
    return st.name, U * S


def _cached(checkpoint, name: str, compute) -> np.ndarray:
    """``compute()``, or its result saved in the checkpoint folder by an earlier (interrupted) run."""
    if checkpoint is None:
        return compute()
    f = Path(checkpoint) / f"{name}.npy"
    if f.exists():
        return np.load(f)
    out = compute()
    f.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(f) as fh:
        np.save(fh, out)
    return out


def _gram_of(path: str, channel, memory, checkpoint=None) -> np.ndarray:
    return outofcore.gram_matrix(path, channel=channel, memory=memory, progress=False, checkpoint=checkpoint)[0]


def _check_database(stores: list[BtfStore]) -> None:
    first = stores[0]
    for st in stores[1:]:
        if st.sampling.n != first.sampling.n or st.sampling != first.sampling:
            raise ShapeError(
                f"{st.path}: sampling differs from {first.path}'s ({st.sampling.n} vs "
                f"{first.sampling.n} angle pairs); a common basis needs one sampling"
            )


def train_basis(
    stores,
    k: int,
    *,
    rank: int = 512,
    channel: str = "logY",
    method: str = "merge",
    svd_method: str = "auto",
    memory=None,
    client=None,
    width: int | None = None,
    rng: int = 0,
    name: str = "basis",
    checkpoint=None,
    progress: bool = True,
) -> Basis:
    """A common basis of ``k`` vectors from a database of BTF stores, in bounded memory.

    Parameters
    ----------
    stores : sequence of BtfStore or paths
        One material each, all on one sampling.
    k : int
        Basis vectors (the basis size, as in :func:`linbtf.basis.train`).
    rank : int
        Per-material fit rank r (merge; the paper: 512).
    channel : str
    method : {"merge", "gram"}
        See the module notes.
    svd_method : str
        Backend of the per-material fits (:func:`linbtf.scale.outofcore.svd`).
    memory :
        Budget per fit (per worker on a cluster).
    client : distributed.Client, optional
        Map the fits over its workers and reduce in a tree of tasks.
    width : int, optional
        Tree-merge width (default max(k, 2048), as :func:`linbtf.basis.train`).
    checkpoint : path, optional
        Folder where each finished material's factor (or Gram matrix) and
        each unfinished fit's state are kept: a stopped run resumes without
        redoing them (local runs).

    Returns
    -------
    Basis
        With provenance: materials, ranks, method, sampling.
    """
    from tqdm.auto import tqdm

    sts = [_open(s) for s in stores]
    if not sts:
        raise ShapeError("train_basis needs at least one store")
    _check_database(sts)
    paths = [str(s.path) for s in sts]
    names = [s.name for s in sts]
    n = sts[0].n
    if method == "merge":
        width = max(k, width or max(k, 2048))
        ranks = [min(rank, s.n, s.m) for s in sts]
        if k > min(n, sum(ranks)):  # before any fit: the fits may take hours
            raise ShapeError(
                f"a basis of {k} vectors needs at least {k} training columns and rows; "
                f"have {sum(ranks)} columns and {n} rows"
            )
        if client is not None:
            futs = client.map(
                _us_factor, paths, rank=rank, channel=channel, method=svd_method, memory=memory, rng=rng, pure=False
            )
            parts = [client.submit(operator.itemgetter(1), f, pure=False) for f in futs]
            # The tree of linbtf.basis.merge, each node a task fed by its children's futures.
            U, S = merge(
                parts,
                k,
                width=width,
                rng=rng,
                submit=functools.partial(client.submit, pure=False),
                rows=n,
                columns=ranks,
            )
        else:
            factors = [
                _cached(
                    checkpoint,
                    f"factor-{i}",
                    lambda p=p, i=i: _us_factor(
                        p,
                        rank,
                        channel,
                        svd_method,
                        memory,
                        rng,
                        None if checkpoint is None else Path(checkpoint) / f"fit-{i}",
                    )[1],
                )
                for i, p in enumerate(tqdm(paths, desc="fit", unit="material", disable=not progress))
            ]
            U, S = merge(factors, k, width=width, rng=rng)
        meta = {"name": name, "method": "merge", "ranks": ranks, "svd_method": svd_method, "out_of_core": True}
    elif method == "gram":
        if client is not None:
            from .distributed import tree_sum

            G = tree_sum(client, client.map(_gram_of, paths, channel=channel, memory=memory, pure=False)).result()
        else:
            G = np.zeros((n, n))
            for i, p in enumerate(tqdm(paths, desc="gram", unit="material", disable=not progress)):
                G += _cached(
                    checkpoint,
                    f"gram-{i}",
                    lambda p=p, i=i: _gram_of(
                        p, channel, memory, None if checkpoint is None else Path(checkpoint) / f"gram-{i}"
                    ),
                )
        if not 1 <= k <= n:
            raise ShapeError(f"basis size k must be in [1, {n}], got {k}")
        w, U = top_eigh(G, k, overwrite=True)
        U, S = U.astype(np.float32), np.sqrt(w)
        meta = {"name": name, "method": "gram", "out_of_core": True}
    else:
        raise ArgumentError(f"method must be 'merge' or 'gram', got {method!r}")
    return Basis(U, S, sts[0].sampling, channel=channel, color_model=sts[0].color_model, materials=names, meta=meta)
