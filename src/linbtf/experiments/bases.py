"""The paper's experiment on common bases (den Brok et al. 2015, sections 3.2-3.3; Figure 3).

Protocol: a database of kinds x materials (the paper: 8 woods, 8 leathers, 8
fabrics on Dome II). Every material is fitted to rank r (512) on log Y; the
reference is the relative error of each test material's own rank-128
truncated SVD. In each of 4 rounds a different material of every kind is
held out; a class basis per kind is trained on the kind's other materials and
a global basis on all training materials; the held-out materials are
projected onto both. Errors are averaged over the rounds, per kind.

The global basis is merged from the class bases' weighted factors
(``U_c S_c``), each truncated to the largest basis size studied: the tree
merge of :func:`linbtf.basis.merge` with the classes as its first level.
"""

from __future__ import annotations

import json
import os
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..basis import merge, projection_errors
from ..btf import Btf
from ..deprecation import renamed_keyword, renamed_keywords
from ..errors import ShapeError
from ..model import ChannelModel, fit
from ..rng import integer_seed

__all__ = ["run", "PAPER", "load_database", "fit_database", "FittedDatabase", "basis_summary", "matrix_digest"]

#: What the paper reports (section 3.3), for the side-by-side in the results.
PAPER = {
    "sampling": "dome2 (198 LEDs x 11 cameras x 12 turns = 26,136 pairs)",
    "materials": "8 woods, 8 leathers, 8 fabrics; 4 rounds with 1 test material per class",
    "global_vs_class": "global slightly better than class bases for wood and fabric, very slightly worse for leather",
    "basis_size_matching_rank128": "about 1,500 to 2,200",
    "dimensionality_reduction": "up to 94 %",
}


def load_database(folder: str | os.PathLike) -> list[Btf]:
    """BTF files (any format :func:`linbtf.io.read` opens) of a folder, kind from meta or file name.

    The kind is ``meta["kind"]`` if present, else the file name up to its
    first ``-`` or ``_`` (``wood-03.npz`` is a wood).
    """
    from .. import io

    out = []
    for p in sorted(Path(folder).iterdir()):
        if p.is_file() and not p.name.startswith("."):
            obj = io.read(p)
            if not isinstance(obj, Btf):
                continue
            obj.meta.setdefault("kind", p.stem.replace("_", "-").split("-")[0])
            out.append(obj)
    if not out:
        raise ShapeError(f"{folder}: no BTF files found")
    return out


@dataclass
class FittedDatabase:
    """log Y matrices and per-material fits of a database, grouped by kind."""

    mats: dict[str, np.ndarray]
    models: dict[str, ChannelModel]
    names: list[str]
    kind_of: dict[str, str]
    n: int
    sampling: str

    @property
    def by_kind(self) -> dict[str, list[str]]:
        out = defaultdict(list)
        for name in self.names:
            out[self.kind_of[name]].append(name)
        return dict(out)


def matrix_digest(B: np.ndarray) -> str:
    """A content digest of a matrix (BLAKE2b, 128 bits): which fit and which finished parts belong to it."""
    import hashlib

    return hashlib.blake2b(np.ascontiguousarray(B).data, digest_size=16).hexdigest()


def _cached_fit(path: Path, B: np.ndarray, rank: int) -> ChannelModel | None:
    """The fit :func:`_save_fit` saved of this very matrix (by content digest) at this rank, or None."""
    if not path.is_file():
        return None
    with np.load(path) as z:
        if str(z["digest"]) != matrix_digest(B) or int(z["rank"]) != rank:
            return None
        spectrum = z["spectrum"] if z["spectrum"].size else None
        return ChannelModel(z["U"], z["S"], z["V"], norm2=float(z["norm2"]), spectrum=spectrum)


def _save_fit(path: Path, model: ChannelModel, B: np.ndarray, rank: int) -> None:
    from .._atomic import atomic_write

    with atomic_write(path) as fh:
        np.savez(
            fh,
            U=model.U,
            S=model.S,
            V=model.V,
            norm2=model.norm2,
            digest=matrix_digest(B),
            rank=rank,
            spectrum=np.zeros(0) if model.spectrum is None else model.spectrum,
        )


def fit_database(
    source,
    *,
    total: int | None = None,
    rank: int = 512,
    rng=None,
    progress: bool = True,
    cache: str | os.PathLike | None = None,
    **deprecated,
) -> FittedDatabase:
    """Fit every material of a database on log Y to rank ``min(rank, n, m)``.

    Parameters
    ----------
    source : iterable of Btf
        Each with ``meta["kind"]``, all on one sampling; consumed once.
    cache : path-like, optional
        A folder of finished fits (``fit-{name}.npz``): a material whose fit
        of the same matrix (by content digest) and rank is there is not fitted again, and
        every new fit is saved there as soon as it is done, so an interrupted
        experiment resumes (the matrices are rendered or read again: cheap
        beside the fits).
    rng : numpy.random.Generator or int, optional
        Random state of the fits (default 0; :func:`linbtf.rng.integer_seed`).
        Formerly ``seed=`` (still accepted, with a DeprecationWarning).
    """
    from tqdm.auto import tqdm

    rng = renamed_keyword(deprecated, "seed", "rng", rng, "experiments.bases.fit_database")
    seed = integer_seed(0 if rng is None else rng)

    mats, models, names, kind_of = {}, {}, [], {}
    n = samp_name = None
    for btf in tqdm(source, total=total, desc="render + fit", unit="material", disable=not progress):
        kind = btf.meta.get("kind")
        if kind is None:
            raise ShapeError(f"material {btf.name!r} has no kind (meta['kind'])")
        if n is None:
            n, samp_name = btf.n, btf.sampling.name
        elif btf.n != n:
            raise ShapeError(f"material {btf.name!r} has {btf.n} angle pairs, the others {n}")
        conv = btf.to_color_model("ubo2014")
        B = np.ascontiguousarray(conv.matrix("logY"))
        r = min(rank, *B.shape)
        saved = None if cache is None else Path(cache) / f"fit-{btf.name}.npz"
        model = None if saved is None else _cached_fit(saved, B, r)
        if model is None:
            model = fit(conv, r, channel="logY", rng=seed)["logY"]
            if saved is not None:
                saved.parent.mkdir(parents=True, exist_ok=True)
                _save_fit(saved, model, B, r)
        mats[btf.name], models[btf.name] = B, model
        names.append(btf.name)
        kind_of[btf.name] = kind
    if not names:
        raise ShapeError("the database is empty")
    return FittedDatabase(mats, models, names, kind_of, n, samp_name)


def prepare(
    btfs, kinds, per_kind, size, sampling, rank, rounds, seed, progress, *, cache=None
) -> tuple[FittedDatabase, int]:
    """The fitted database of an experiment (given, or synthetic) and the rounds it allows.

    Every round holds out one material per kind, so a kind of p materials
    allows at most p - 1 rounds.
    """
    from ..synth import iter_database

    source = (
        btfs
        if btfs is not None
        else iter_database(kinds=kinds, per_kind=per_kind, size=size, sampling=sampling, rng=seed)
    )
    total = len(btfs) if btfs is not None else len(kinds) * per_kind
    db = fit_database(source, total=total, rank=rank, rng=seed, progress=progress, cache=cache)
    rounds = min(rounds, min(len(v) for v in db.by_kind.values()) - 1)
    if rounds < 1:
        raise ShapeError("every kind needs at least two materials (one to test, one to train)")
    return db, rounds


def basis_summary(curve: np.ndarray, reference: float, n: int, sizes) -> dict:
    """Errors at some basis sizes, the first size that matches ``reference``, and the reduction it means.

    Parameters
    ----------
    curve : ndarray, shape (K,)
        Projection error for basis sizes 1..K.
    reference : float
        The error to match (the test material's own low-rank SVD).
    n : int
        Extrinsic dimension (angle pairs): the reduction is ``1 - k / n``.
    sizes : iterable of int
        Sizes to tabulate (those above K are skipped).
    """
    hit = np.flatnonzero(curve <= reference)
    k_match = int(hit[0]) + 1 if hit.size else None
    return {
        "error_at_size": {str(k): float(curve[k - 1]) for k in sizes if k <= curve.size},
        "size_matching_reference": k_match,
        "dimensionality_reduction": (1 - k_match / n) if k_match else None,
    }


def _sizes_grid(kmax: int) -> list[int]:
    grid = [8, 16, 32, 64, 128, 192, 256, 384, 512, 768, 1024, 1280, 1536, 1792, 2048, 2560, 3072, 4096]
    return [k for k in grid if k <= kmax] + ([kmax] if kmax not in grid else [])


def run(
    out: str | os.PathLike,
    *,
    btfs: list[Btf] | None = None,
    kinds=("wood", "leather", "fabric"),
    per_kind: int = 8,
    size: int = 32,
    sampling: str = "dome2",
    rank: int = 512,
    reference_rank: int = 128,
    rounds: int = 4,
    k_max: int | None = None,
    rng=None,
    progress: bool = True,
    resume: bool = False,
    **deprecated,
) -> dict:
    """Run the experiment; write ``results.json``, ``figure3.png`` and ``report.html`` into ``out``.

    With ``resume``, every material's fit and every round's error curves are
    kept in ``out/parts`` as soon as they are done, and a rerun into the same
    folder computes only what is missing (a fit is reused only for the same
    matrix, by content, and rank; a round only for the same configuration).

    Parameters
    ----------
    out : path-like
    btfs : list of Btf, optional
        The database (each with ``meta["kind"]``); default: the synthetic one.
    kinds, per_kind, size, sampling
        The synthetic database, when ``btfs`` is not given.
    rng : numpy.random.Generator or int, optional
        Random state of the database, the fits and the merges (default 0; an
        integer is the seed as it is: :func:`linbtf.rng.integer_seed`).
        Formerly ``seed=`` (still accepted, with a DeprecationWarning).
    rank : int
        Per-material fit rank r (capped by the data).
    reference_rank : int
        Rank of the test material's own SVD that bases must match (the paper: 128).
    rounds : int
        Rounds, each with a different test material per kind (at most the
        materials per kind minus one).
    k_max : int
        Largest basis size k studied (default 2048, capped by the data).
        Formerly ``max_size``, which still works with a DeprecationWarning.
    resume : bool
        Keep and reuse finished parts in ``out/parts``.

    Returns
    -------
    dict
        The content of results.json.
    """
    from tqdm.auto import tqdm

    from ..report import Report, figures

    former = renamed_keywords(deprecated, {"max_size": ("k_max", k_max), "seed": ("rng", rng)}, "experiments.bases.run")
    k_max = 2048 if former["max_size"] is None else int(former["max_size"])
    seed = integer_seed(0 if former["seed"] is None else former["seed"])
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    parts_dir = out / "parts" if resume else None
    db, rounds = prepare(btfs, kinds, per_kind, size, sampling, rank, rounds, seed, progress, cache=parts_dir)
    mats, models, names, n, samp_name, by_kind = db.mats, db.models, db.names, db.n, db.sampling, db.by_kind
    kinds = list(by_kind)
    k_max = min(k_max, n, min((len(v) - 1) * models[v[0]].rank for v in by_kind.values()))
    sizes = _sizes_grid(k_max)

    # 2. rounds
    curves = {kind: {"class": [], "global": [], "reference": []} for kind in kinds}
    # A round's curves are reused only for the very same materials, fits and bases.
    import hashlib

    config = {
        "materials": [[nm, db.kind_of[nm], matrix_digest(mats[nm])] for nm in names],
        "rank": rank,
        "k_max": k_max,
        "seed": seed,
        "reference_rank": reference_rank,
    }
    key = hashlib.blake2b(json.dumps(config).encode(), digest_size=8).hexdigest()
    for rnd in tqdm(range(rounds), desc="rounds", unit="round", disable=not progress):
        tests = {kind: by_kind[kind][rnd] for kind in kinds}
        saved = None if parts_dir is None else parts_dir / f"round-{rnd}-{key}.npz"
        if saved is not None and saved.is_file():
            with np.load(saved) as z:
                for kind in kinds:
                    for which in ("class", "global"):
                        curves[kind][which].append(z[f"{kind}__{which}"])
                    curves[kind]["reference"].append(float(z[f"{kind}__reference"]))
            continue
        class_bases = {}
        for kind in kinds:
            train_names = [nm for nm in by_kind[kind] if nm != tests[kind]]
            parts = [models[nm].U * models[nm].S for nm in train_names]
            U, S = merge(parts, k_max, width=k_max, rng=seed)
            class_bases[kind] = (U, S)
        Ug, _ = merge([U * S.astype(np.float32) for U, S in class_bases.values()], k_max, width=k_max, rng=seed)
        for kind, test in tests.items():
            B = mats[test]
            curves[kind]["class"].append(projection_errors(class_bases[kind][0], B))
            curves[kind]["global"].append(projection_errors(Ug, B))
            curves[kind]["reference"].append(float(models[test].error_curve()[reference_rank]))
        if saved is not None:
            from .._atomic import atomic_write

            with atomic_write(saved) as fh:
                np.savez(
                    fh,
                    **{
                        f"{kind}__{which}": curves[kind][which][-1]
                        for kind in kinds
                        for which in ("class", "global", "reference")
                    },
                )

    # 3. averages, crossings
    results = {
        "kinds": {},
        "sizes": sizes,
        "n": n,
        "sampling": samp_name,
        "rank": rank,
        "reference_rank": reference_rank,
        "rounds": rounds,
        "materials": names,
        "paper": PAPER,
    }
    for kind, c in curves.items():
        ref = float(np.mean(c["reference"]))
        entry = {"reference_error": ref, "test_materials": [by_kind[kind][r] for r in range(rounds)]}
        for which in ("class", "global"):
            avg = np.mean(np.vstack(c[which]), axis=0)  # error for sizes 1..k_max
            entry[which] = basis_summary(avg, ref, n, sizes)
            entry[which + "_curve"] = avg
        results["kinds"][kind] = entry
    results["seconds"] = time.perf_counter() - t_start

    fig = figures.basis_errors(results)
    figures.save(fig, out / "figure3.png")
    for entry in results["kinds"].values():
        entry.pop("class_curve")
        entry.pop("global_curve")
    rep = Report("linbtf experiment: common ABRDF bases (cf. the paper's Figure 3)")
    rep.paragraph(
        f"{len(names)} materials of kinds {', '.join(kinds)} on {samp_name} (n = {n}); rank-{rank} "
        f"fits of log Y; {rounds} rounds with one held-out material per kind; bases up to {k_max} "
        f"vectors. Reference: each test material's own rank-{reference_rank} SVD."
    )
    rep.figure("figure3.png", caption="Average relative projection error of class and global bases, per kind.")
    rows = []
    for kind, e in results["kinds"].items():
        rows.append(
            [
                kind,
                e["reference_error"],
                e["class"]["size_matching_reference"] or f"> {k_max}",
                e["global"]["size_matching_reference"] or f"> {k_max}",
                e["global"]["dimensionality_reduction"] or float("nan"),
            ]
        )
    rep.table(
        [
            "kind",
            f"rank-{reference_rank} error",
            "class basis size to match",
            "global basis size to match",
            "reduction (global)",
        ],
        rows,
    )
    rep.paragraph("The paper (Dome II data): " + "; ".join(f"{k}: {v}" for k, v in PAPER.items()), css="note")
    rep.write(out / "report.html")
    from .._atomic import atomic_write

    with atomic_write(out / "results.json", "w") as fh:
        json.dump(results, fh, indent=1)
    return results
