"""One entry for a fit of data on disk: in memory or out of core, chosen against a budget and reported.

:func:`plan_fit` decides, :func:`fit_file` runs the fit the plan chose
(:func:`linbtf.model.fit` on the BTF read into memory, or
:func:`linbtf.scale.database.fit_store` in column blocks) and returns the
model with the plan and its errors under keys that say what they are:
``measured`` (on the data, in memory) and ``estimated`` (the SVD method's
own estimate, the only one out of core without another pass).
:func:`linbtf.workflows.fitting.fit_file` adds the colour model chosen by
held-out error (it needs the evaluation, a layer above); ``linbtf fit`` is
that entry plus argument parsing and printing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ArgumentError

if TYPE_CHECKING:
    from ..model import LinearModel

__all__ = ["IN_MEMORY_FACTOR", "FitPlan", "FitReport", "plan_fit", "fit_file"]

#: An in-memory fit holds the BTF, its copy in the fitting colour model, one channel's matrix and
#: the SVD's temporaries: about this many times the BTF's float32 size (measured peak for a
#: 3-channel ubo2014 fit: 2.2x to 2.4x).
IN_MEMORY_FACTOR = 2.5


@dataclass
class FitPlan:
    """Where a fit of ``path`` runs, and why.

    Attributes
    ----------
    kind : {"store", "btf", "file"}
        A Zarr store, a UBO2014 ``.btf`` (both readable in column blocks), or
        any other BTF file (read whole).
    data : BtfStore, UboFile or path
        The opened data.
    nbytes : int or None
        Its float32 size (None for a file that must be read to know it).
    budget : int
        The memory budget in bytes.
    out_of_core : bool
    why : str
    """

    kind: str
    data: object
    nbytes: int | None
    budget: int
    out_of_core: bool
    why: str


def plan_fit(path, *, memory=None, out_of_core: bool | None = None) -> FitPlan:
    """In memory or out of core for a fit of ``path`` within ``memory``.

    Parameters
    ----------
    path : path
        A Zarr store, a ``.btf`` file or any BTF file :func:`linbtf.io.read` reads.
    memory : int or str, optional
        Budget (default half of the memory available,
        :func:`linbtf.scale.source.memory_budget`). Data up to
        ``budget / IN_MEMORY_FACTOR`` bytes is fitted in memory.
    out_of_core : bool, optional
        Force the choice (True: column blocks, e.g. for a cluster or a
        checkpoint); a file that is neither a store nor a ``.btf`` cannot be
        fitted out of core.

    Returns
    -------
    FitPlan
    """
    from ..io.store import BtfStore, is_store
    from ..io.ubo import is_ubo, open_btf
    from .source import memory_budget

    budget = memory_budget(memory)
    data: object
    nbytes: int | None
    if is_store(path):
        st = BtfStore(path)
        kind, data, nbytes = "store", st, st.nbytes
    elif is_ubo(path):
        f = open_btf(path)
        kind, data, nbytes = "btf", f, 4 * f.C * f.n * f.m
    else:
        kind, data, nbytes = "file", path, None
    if out_of_core and kind == "file":
        raise ArgumentError(
            f"{path}: fitting out of core reads a Zarr store or a .btf file (linbtf convert FILE STORE.zarr)"
        )
    if out_of_core is None:
        out_of_core = nbytes is not None and IN_MEMORY_FACTOR * nbytes > budget
        if out_of_core:
            assert nbytes is not None
            why = f"{IN_MEMORY_FACTOR} x {nbytes / 2**20:.0f} MiB of data exceeds the {budget / 2**20:.0f} MiB budget"
        elif nbytes is None:
            why = "not a store or a .btf: read whole"
        else:
            why = f"{IN_MEMORY_FACTOR} x {nbytes / 2**20:.1f} MiB of data fits the {budget / 2**20:.0f} MiB budget"
    else:
        why = "out of core requested" if out_of_core else "in memory requested"
    return FitPlan(kind, data, nbytes, budget, bool(out_of_core), why)


@dataclass(kw_only=True)
class FitReport:
    """What :func:`fit_file` returns: the model, where it was fitted and why, and its errors.

    It unpacks as ``model, plan, errors = fit_file(...)``.

    Attributes
    ----------
    model : LinearModel
        ``model.infos`` holds each channel's SVD info.
    plan : FitPlan
    errors : dict
        ``{"measured": {channel: float} or None, "estimated": {channel: float}}``: measured on the
        data (in memory), and the SVD method's own estimate (the only one out of core without another
        pass).
    seconds : float
        Wall time of the fit (with the colour model's choice, without the read).
    color_model_choice : dict or None
        Where a chooser picked the colour model, its record (also in ``model.meta``).
    """

    model: LinearModel
    plan: FitPlan
    errors: dict
    seconds: float
    color_model_choice: dict | None = None

    def __iter__(self):
        return iter((self.model, self.plan, self.errors))

    def summary(self) -> dict:
        """The report as JSON-ready values: what ``linbtf fit --json`` prints of it.

        ``relative_error`` is the measured error in memory and the estimate out of core; the keys
        ``relative_error_measured`` and ``relative_error_estimate`` say which is which. Out of core
        also the block width, the bytes read, the read throughput and what ``auto`` measured, per
        channel.
        """
        infos = self.model.infos or {}
        out = {
            "color_model": self.model.color_model,
            "relative_error": self.errors["measured"] or self.errors["estimated"],
            "fit_seconds": self.seconds,
            "out_of_core": self.plan.out_of_core,
            "why": self.plan.why,
            "relative_error_measured": self.errors["measured"],
            "relative_error_estimate": self.errors["estimated"],
            "memory_budget": self.plan.budget,
            "method": {ch: i.method for ch, i in infos.items()},
            "passes": {ch: i.passes for ch, i in infos.items()},
        }
        if self.plan.out_of_core:
            out.update(
                block_columns={ch: i.block_columns for ch, i in infos.items()},
                bytes_read=sum(i.bytes_read for i in infos.values()),
                read_throughput={ch: i.read_throughput for ch, i in infos.items()},
                reason={ch: i.reason for ch, i in infos.items()},
                auto={ch: i.auto for ch, i in infos.items()},
            )
        if self.color_model_choice is not None:
            out["color_model_choice"] = self.color_model_choice
        return out


def fit_file(
    path,
    rank: int,
    *,
    memory=None,
    out_of_core: bool | None = None,
    channel=None,
    color_model="ubo2014",
    method: str = "auto",
    backend: str = "numpy",
    progress: bool = False,
    client=None,
    workers: int | None = None,
    scheduler: str | None = None,
    checkpoint=None,
    checkpoint_seconds: float = 30.0,
    encoding=None,
    annotate=None,
) -> FitReport:
    """Fit ``path`` in memory or out of core (:func:`plan_fit`); the model, the plan and the errors.

    Parameters
    ----------
    path : path
    rank : int
        Components per channel (checked once, by the SVD entry the plan leads to).
    memory, out_of_core
        As :func:`plan_fit`. A ``client`` or a ``checkpoint`` fits out of core.
    channel : str, optional
        Fit one channel only.
    color_model : {"rgb", "yuv", "ubo2014"} or callable
        The colour model, or a chooser ``choose(btf, rank) -> dict`` given the BTF read into
        memory, whose ``"chosen"`` names the model (``linbtf.workflows.fit_file``'s ``"auto"``
        passes one); its record goes to ``model.meta["color_model_choice"]``. A chooser needs the
        data in memory and all channels.
    method, backend
        As :func:`linbtf.fit` (out of core: :func:`linbtf.scale.outofcore.svd`).
    progress : bool
    client : distributed.Client, optional
        Out of core on this cluster (a Zarr store).
    workers, scheduler : optional
        Out of core on a cluster this call starts (:func:`linbtf.scale.distributed.cluster`: a local
        one of ``workers`` processes, or the scheduler at that address), after the checks that need
        none (a Zarr store, the numpy backend).
    checkpoint, checkpoint_seconds
        Out of core, locally: resumable state.
    encoding : str, optional
        How :func:`linbtf.io.read` decodes a file read whole.
    annotate : callable, optional
        In memory: ``annotate(model, btf)`` after the fit, while the data are read, for what a
        higher layer records from them (``linbtf.workflows.fit_file`` passes
        :func:`linbtf.render.record_smooth_choice`).

    Returns
    -------
    FitReport
        Unpacks as ``model, plan, errors``.

    Raises
    ------
    ArgumentError
        A chooser with ``channel`` or out of core; a cluster for anything but a Zarr store; a file
        that holds no BTF (:func:`linbtf.io.files.read_btf`).
    """
    import time

    chooser = color_model if callable(color_model) else None
    if chooser is not None and channel:
        # before the read: a refusal of the arguments alone costs nothing
        raise ArgumentError(
            f"channel {channel!r}: a channel of one colour model; with the colour model chosen from the "
            "data it is not known yet (name one: rgb, yuv, ubo2014)"
        )
    on_cluster = client is not None or bool(workers or scheduler)
    if on_cluster or checkpoint is not None:
        out_of_core = True
    plan = plan_fit(path, memory=memory, out_of_core=out_of_core)
    channels = [channel] if channel else None
    if plan.out_of_core:
        if chooser is not None:
            raise ArgumentError(
                f"{path}: choosing the colour model fits every candidate on held-out splits in memory; "
                "out of core, name one (rgb, yuv, ubo2014)"
            )
        from .database import check_cluster_backend, fit_store

        if on_cluster:
            if plan.kind != "store":
                raise ArgumentError(f"{path}: a cluster fit reads a Zarr store (linbtf convert FILE STORE.zarr)")
            check_cluster_backend(backend)

        def fitted(client):
            return fit_store(
                plan.data,
                rank,
                channels=channels,
                memory=plan.budget,
                method=method,
                color_model=color_model,
                client=client,
                checkpoint=checkpoint,
                checkpoint_seconds=checkpoint_seconds,
                progress=progress,
                backend=backend,
            )

        t0 = time.perf_counter()
        if client is None and (workers or scheduler):
            from .distributed import cluster

            with cluster(scheduler=scheduler, workers=workers) as started:
                model = fitted(started)
        else:
            model = fitted(client)
        seconds = time.perf_counter() - t0
        estimated = {ch: i.error_estimate for ch, i in model.infos.items()}
        return FitReport(model=model, plan=plan, errors={"measured": None, "estimated": estimated}, seconds=seconds)
    from ..io.files import read_btf
    from ..model import fit

    # a BTF (a model or a basis is refused by name), lossy negatives floored and counted in meta
    btf = read_btf(Path(path), **({"encoding": encoding} if encoding else {}))
    t0 = time.perf_counter()
    choice = None
    if chooser is not None:
        choice = chooser(btf, rank)
        color_model = choice["chosen"]
    model = fit(
        btf,
        rank,
        channel=channel,
        color_model=color_model,
        method=method,
        memory=plan.budget,
        progress=progress,
        backend=backend,
    )
    if choice is not None:
        model.meta["color_model_choice"] = choice
    if annotate is not None:
        annotate(model, btf)
    seconds = time.perf_counter() - t0
    estimated = {ch: i.error_estimate for ch, i in (model.infos or {}).items()}
    errors = {"measured": model.relative_error(btf), "estimated": estimated}
    return FitReport(model=model, plan=plan, errors=errors, seconds=seconds, color_model_choice=choice)
