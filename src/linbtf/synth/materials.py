"""Seeded synthetic materials and databases of them, as :class:`~linbtf.btf.Btf` objects."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from ..btf import Btf
from ..deprecation import renamed_keyword
from ..errors import ShapeError
from ..rng import as_generator, seed_of
from ..sampling import Sampling, preset
from .shading import render, render_blocks
from .surfaces import KIND_IDS, KINDS, make_surface

__all__ = ["material", "material_to_store", "database", "iter_database", "KINDS", "PAPER_KINDS"]

#: The three classes of the paper's database (section 3.2).
PAPER_KINDS = ("wood", "leather", "fabric")

#: Largest texel count a single material may have: beyond this the (3, n, m) float32 result
#: would not fit the memory of the machines linbtf targets; use a smaller size or tiles.
_MAX_VALUES = 3 << 30


def _as_rng(rng) -> tuple[np.random.Generator, int | None]:
    """The generator of ``rng`` (coerced by :func:`linbtf.rng.as_generator`) and its integer seed, if any."""
    gen = as_generator(rng)
    return gen, (int(rng) if isinstance(rng, (int, np.integer)) else None)


def _database_seed(rng, deprecated: dict, where: str) -> int:
    """The database's integer seed from ``rng`` (or the former ``seed=``, with a DeprecationWarning)."""
    old = renamed_keyword(deprecated, "seed", "rng", None, where)
    rng = rng if old is None else old
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        as_generator(rng)  # refuses a negative seed
        return int(rng)  # an int gives the database the former seed= gave
    return seed_of(rng)


def _as_shape(size) -> tuple[int, int]:
    if isinstance(size, (int, np.integer)):
        size = (int(size), int(size))
    try:
        h, w = (int(s) for s in size)
    except (TypeError, ValueError):
        raise ShapeError(f"size must be an int or (h, w), got {size!r}") from None
    if h < 4 or w < 4:
        raise ShapeError(f"a material needs at least 4 x 4 texels, got {h} x {w}")
    return h, w


def _as_sampling(sampling) -> Sampling:
    return preset(sampling) if isinstance(sampling, str) else sampling


def material(
    kind: str, size=64, *, sampling: Sampling | str = "dome1", rng=None, name: str | None = None, progress: bool = False
) -> Btf:
    """Render one procedural material as a linear HDR RGB BTF.

    Parameters
    ----------
    kind : {"wood", "leather", "fabric", "specular", "relief", "tile"}
    size : int or (int, int)
        Texels per side, or (h, w).
    sampling : Sampling or str
        The angle pairs, or a preset name.
    rng : numpy.random.Generator, int or None
        Source of the material's parameters and noise; an int seed makes the
        material reproducible.
    name : str, optional
        Default ``"{kind}"`` or ``"{kind}-s{seed}"``.
    progress : bool
        Show a progress bar.

    Returns
    -------
    Btf
        RGB, float32, shape (3, n, h * w); ``meta`` holds kind, seed and the
        drawn parameters.
    """
    if kind not in KINDS:
        raise ShapeError(f"unknown material kind {kind!r}; choose one of {sorted(KINDS)}")
    shape = _as_shape(size)
    sampling = _as_sampling(sampling)
    if 3 * sampling.n * shape[0] * shape[1] > _MAX_VALUES:
        gib = 3 * sampling.n * shape[0] * shape[1] * 4 / 2**30
        raise ShapeError(
            f"a {shape[0]} x {shape[1]} material on {sampling.n} angle pairs would take {gib:.1f} GiB; "
            "choose a smaller size"
        )
    gen, seed = _as_rng(rng)
    surface = make_surface(kind, shape, gen)
    data = render(surface, sampling, progress=progress)
    if name is None:
        name = kind if seed is None else f"{kind}-s{seed}"
    # The renderer's values include the light's cosine (linbtf.render.mitsuba and the .btf flag read this).
    meta = {"kind": kind, "seed": seed, "generator": "linbtf.synth", "params": surface.params, "cosine_in_data": True}
    return Btf(data, sampling, shape, color_model="rgb", name=name, meta=meta)


def material_to_store(
    path,
    kind: str,
    size=64,
    *,
    sampling: Sampling | str = "ubo2014",
    rng=None,
    color_model: str = "rgb",
    name: str | None = None,
    workers: int | None = None,
    progress: bool = False,
):
    """Render one procedural material straight into a BTF store, a shard of texels at a time.

    The same material as :func:`material` with the same arguments (same
    seed, same values), but never whole in memory: each block of texel
    columns is shaded (:func:`~linbtf.synth.shading.render_blocks`, blocks in
    parallel threads), converted to ``color_model`` and written, so a
    material larger than memory (400 x 400 texels on ``ubo2014``: 3 x 14.6 GB)
    can be rendered. The store appears at ``path`` only when complete
    (:func:`linbtf.io.store.create_btf_store`).

    Parameters
    ----------
    path : str or path-like
        The ``.zarr`` store to create.
    kind, size, sampling, rng, name
        As for :func:`material`.
    color_model : {"rgb", "yuv", "ubo2014"}
        Channels stored: linear RGB, or a :data:`linbtf.color.COLOR_MODELS`
        transform of it (``ubo2014``: log Y, U/Y, V/Y, the model linbtf fits).
    workers : int, optional
        Rendering threads (default: the available cores).
    progress : bool
        A progress bar over blocks.

    Returns
    -------
    pathlib.Path
        The store.
    """
    from tqdm.auto import tqdm

    from .. import color
    from ..io.store import create_btf_store, data_chunks

    if kind not in KINDS:
        raise ShapeError(f"unknown material kind {kind!r}; choose one of {sorted(KINDS)}")
    if color_model not in color.COLOR_MODELS:
        raise ShapeError(f"unknown colour model {color_model!r}; choose one of {sorted(color.COLOR_MODELS)}")
    shape = _as_shape(size)
    sampling = _as_sampling(sampling)
    gen, seed = _as_rng(rng)
    surface = make_surface(kind, shape, gen)
    if name is None:
        name = kind if seed is None else f"{kind}-s{seed}"
    meta = {"kind": kind, "seed": seed, "generator": "linbtf.synth", "params": surface.params}
    m = shape[0] * shape[1]
    width = data_chunks(sampling.n, m)[1][1]  # one shard per write: no shard is read back and rewritten
    with create_btf_store(
        path, sampling, shape, channels=color.COLOR_MODELS[color_model], color_model=color_model, name=name, meta=meta
    ) as writer:
        bar = tqdm(total=m, desc="render", unit="texel", disable=not progress, leave=False)

        def to_model(block):  # in the rendering threads, in parallel
            return color.convert(block, "rgb", color_model, axis=0).astype(np.float32, copy=False)

        for start, block in render_blocks(
            surface, sampling, width, workers=workers, then=None if color_model == "rgb" else to_model
        ):
            writer.write_columns(start, block)
            bar.update(block.shape[2])
        bar.close()
    from pathlib import Path

    return Path(path)


def _database_seeds(kinds: Sequence[str], per_kind: int, seed: int):
    # One SeedSequence per (kind, index): adding kinds or materials never changes the others.
    for kind in kinds:  # validated by the caller
        for i in range(per_kind):
            yield kind, i, np.random.SeedSequence([int(seed), KIND_IDS[kind], i])


def iter_database(
    *,
    kinds: Sequence[str] = PAPER_KINDS,
    per_kind: int = 8,
    size=32,
    sampling: Sampling | str = "dome2",
    rng=0,
    progress: bool = False,
    **deprecated,
) -> Iterator[Btf]:
    """Render a database one material at a time (bounded memory).

    Materials are named ``"{kind}-{i:02d}"``; see :func:`database`.
    """
    for kind in kinds:
        if kind not in KINDS:
            raise ShapeError(f"unknown material kind {kind!r}; choose from {sorted(KINDS)}")
    if per_kind < 1:
        raise ShapeError(f"per_kind must be >= 1, got {per_kind}")
    seed = _database_seed(rng, deprecated, "iter_database")
    sampling = _as_sampling(sampling)
    from tqdm.auto import tqdm

    seeds = list(_database_seeds(kinds, per_kind, seed))
    for kind, i, ss in tqdm(seeds, desc="materials", unit="material", disable=not progress):
        btf = material(kind, size, sampling=sampling, rng=np.random.default_rng(ss), name=f"{kind}-{i:02d}")
        btf.meta.update(seed=int(seed), index=i)
        yield btf


def database(
    *,
    kinds: Sequence[str] = PAPER_KINDS,
    per_kind: int = 8,
    size=32,
    sampling: Sampling | str = "dome2",
    rng=0,
    progress: bool = False,
    **deprecated,
) -> list[Btf]:
    """A database like the paper's: ``per_kind`` materials of each kind.

    Parameters
    ----------
    kinds : sequence of str
        Material kinds (default the paper's wood, leather, fabric).
    per_kind : int
        Materials per kind (the paper: 8).
    size : int or (int, int)
        Texels per side.
    sampling : Sampling or str
        Default the paper's ``dome2``.
    rng : int or numpy.random.Generator
        Database seed (a Generator gives one, :func:`linbtf.rng.seed_of`);
        material (kind, i) is the same whatever else is asked for. Formerly
        ``seed=`` (still accepted, with a DeprecationWarning).

    Returns
    -------
    list of Btf
        Kind by kind. The whole list is held in memory: 3 x n x m float32 per
        material; use :func:`iter_database` to stream.
    """
    seed = _database_seed(rng, deprecated, "database")
    return list(
        iter_database(kinds=kinds, per_kind=per_kind, size=size, sampling=sampling, rng=seed, progress=progress)
    )
