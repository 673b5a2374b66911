"""The questions the paper leaves open (den Brok et al. 2015, section 5), as experiments.

1. **Training-set size.** How does a global basis' projection error change
   with the number of training materials? Global bases from random subsets
   of N training materials, tested on held-out materials of every kind.
2. **Automatic clustering.** Do clusters found from the data beat the
   hand-made kinds as class bases? Training materials are clustered by the
   chordal distance between their leading ABRDF subspaces (average linkage,
   as many clusters as kinds); each held-out material is coded over the
   cluster basis it is closest to (nearest class subspace) and compared with
   the basis of its own hand-made kind.
3. **Spatial scale.** A material and its 2x and 4x box-downsampled versions
   (radiance averaged over texel blocks, then log Y): how many components
   each needs, and how well a global basis trained at full resolution codes
   the coarser versions.

All three share the per-material fits of :func:`linbtf.experiments.bases.fit_database`.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..basis import merge, projection_errors
from ..color import EPS
from ..deprecation import renamed_keyword
from ..errors import ArgumentError, ShapeError
from ..model import ChannelModel
from ..rng import integer_seed
from ..similarity import chordal_distance
from .bases import prepare

__all__ = ["run", "subspace_distance_matrix", "cluster_purity", "downsample_log_y"]


def subspace_distance_matrix(models: list[ChannelModel], *, dims: int = 32) -> np.ndarray:
    """Chordal distances ``sqrt(sum sin^2 theta)`` between the materials' leading ``dims`` ABRDF subspaces."""
    Us = [m.U[:, : min(dims, m.rank)].astype(np.float64) for m in models]
    D = np.zeros((len(Us), len(Us)))
    for i in range(len(Us)):
        for j in range(i + 1, len(Us)):
            D[i, j] = D[j, i] = chordal_distance(Us[i], Us[j])
    return D


def cluster_purity(clusters: Mapping[Any, Sequence[str]], kind_of: Mapping[str, str]) -> float:
    """The purity of a clustering against the hand-made kinds.

    ``sum over clusters of (the count of its most frequent kind) / (materials clustered)``:
    1 when every cluster holds one kind; as low as the largest kind's share
    when the clusters ignore the kinds (1/2 for two kinds of equal size).

    Parameters
    ----------
    clusters : mapping label -> sequence of str
        The material names of each cluster (every material in one cluster).
    kind_of : mapping str -> str
        The hand-made kind of each material.

    Returns
    -------
    float in (0, 1]

    Raises
    ------
    ShapeError
        No material in any cluster.
    """
    total = sum(len(members) for members in clusters.values())
    if total == 0:
        raise ShapeError("cluster purity of an empty clustering")
    return sum(max(Counter(kind_of[nm] for nm in members).values()) for members in clusters.values() if members) / total


def downsample_log_y(B: np.ndarray, shape: tuple[int, int], factor: int) -> np.ndarray:
    """Box-downsample a log Y BTF matrix by ``factor`` per side, averaging radiance (not logs).

    Parameters
    ----------
    B : ndarray, shape (n, h * w)
        ``log(Y + eps)``.
    shape : (h, w)
    factor : int

    Returns
    -------
    ndarray, shape (n, (h // factor) * (w // factor)), float32
    """
    h, w = shape
    if factor < 1 or h % factor or w % factor:
        raise ShapeError(f"{h} x {w} texels cannot be downsampled by {factor}")
    Y = np.exp(B.astype(np.float64)) - EPS
    Y = Y.reshape(B.shape[0], h // factor, factor, w // factor, factor).mean(axis=(2, 4))
    return np.log(np.maximum(Y, 0) + EPS).reshape(B.shape[0], -1).astype(np.float32)


def _global_basis(db, names, k, seed):
    parts = [db.models[nm].U * db.models[nm].S for nm in names]
    k = min(k, sum(p.shape[1] for p in parts), db.n)
    return merge(parts, k, width=k, rng=seed)[0]


def _scale_experiment(db, by_kind, kinds, sizes, kmax, seed) -> dict:
    """Experiment 3: components needed by a test material and its 2x, 4x downsampled versions."""
    from ..linalg import rank_for_error, truncated_svd

    h = w = int(round(np.sqrt(db.mats[db.names[0]].shape[1])))
    scale = {"factors": [], "rank_for_reference": {}, "global_basis_error": {}}
    tests = [by_kind[k][0] for k in kinds]
    U = _global_basis(db, [nm for nm in db.names if nm not in tests], kmax, seed)

    for f in (1, 2, 4):
        if h % f or (h // f) * (w // f) < 4:
            continue
        scale["factors"].append(f)
        ranks, errs = [], []
        for t in tests:
            Bf = db.mats[t] if f == 1 else downsample_log_y(db.mats[t], (h, w), f)
            r = min(Bf.shape)
            spec = truncated_svd(Bf, r, method="exact").spectrum
            ranks.append(rank_for_error(spec, float(np.sum(spec.astype(np.float64) ** 2)), 0.01))
            errs.append(projection_errors(U, Bf, [min(s, U.shape[1]) for s in sizes]))
        scale["rank_for_reference"][str(f)] = [int(r) for r in ranks]
        scale["global_basis_error"][str(f)] = {str(s): float(v) for s, v in zip(sizes, np.mean(errs, axis=0))}
    scale["target_error"] = 0.01
    scale["test_materials"] = tests
    return scale


def _load_part(path: Path):
    if path.is_file():
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    return None


def _save_part(path: Path, value) -> None:
    from .._atomic import atomic_write

    with atomic_write(path, "w") as fh:
        json.dump(value, fh, indent=1)


def _check_config(path: Path, config: dict) -> None:
    """Refuse to mix finished parts of another configuration into this run."""
    parts = path.parent
    saved = _load_part(path)
    if saved is None:
        _save_part(path, config)
        return
    changed = sorted(k for k in set(saved) | set(config) if saved.get(k) != config.get(k))
    if changed:
        raise ArgumentError(
            f"{parts}: finished parts of another configuration (differs in {', '.join(changed)}); "
            "choose another output folder or start over (resume=False, CLI --restart)"
        )


def run(
    out: str | os.PathLike,
    *,
    btfs=None,
    kinds=("wood", "leather", "fabric"),
    per_kind: int = 8,
    size: int = 32,
    sampling: str = "dome2",
    rank: int = 256,
    rounds: int = 4,
    sizes=(64, 256, 512),
    rng=None,
    progress: bool = True,
    resume: bool = False,
    **deprecated,
) -> dict:
    """Run the three experiments; write ``open_questions.json``, figures and ``report.html`` into ``out``.

    Resumable: every finished piece (each material's fit, each round of
    experiments 1 and 2, experiment 3) is kept in ``out/parts`` as soon as
    it is done, and a rerun into the same folder computes only what is
    missing; its results equal those of an uninterrupted run.

    Parameters
    ----------
    btfs : list of Btf, optional
        A database with ``meta["kind"]``; default the synthetic one.
    rank : int
        Per-material fit rank.
    rounds : int
        Held-out rounds (one test material per kind each).
    sizes : sequence of int
        Basis sizes at which errors are reported.
    rng : numpy.random.Generator or int, optional
        Random state (default 0; an integer is the seed as it is:
        :func:`linbtf.rng.integer_seed`). Formerly ``seed=`` (still accepted,
        with a DeprecationWarning).
    resume : bool
        Reuse the finished parts in ``out/parts``; False (the default, as for
        :func:`linbtf.experiments.bases.run`) deletes them first. The CLI
        resumes unless ``--restart``.

    Raises
    ------
    ArgumentError
        ``out/parts`` holds parts of another configuration (other materials,
        rank, rounds, sizes or seed).
    """
    import shutil

    from tqdm.auto import tqdm

    from ..report import Report, figures
    from .bases import matrix_digest

    rng = renamed_keyword(deprecated, "seed", "rng", rng, "experiments.open_questions.run")
    seed = integer_seed(0 if rng is None else rng)
    t0 = time.perf_counter()
    out = Path(out)
    parts = out / "parts"
    if not resume and parts.exists():
        shutil.rmtree(parts)
    parts.mkdir(parents=True, exist_ok=True)
    # Checked before any fit (cheap), then the materials themselves once rendered or read (by content).
    source = (
        {"materials": [b.name for b in btfs]}
        if btfs is not None
        else {
            "kinds": list(kinds),
            "per_kind": per_kind,
            "size": size,
            "sampling": getattr(sampling, "name", str(sampling)),
        }
    )
    _check_config(
        parts / "config.json",
        {**source, "rank": rank, "rounds": rounds, "sizes": [int(k) for k in sizes], "seed": seed},
    )
    db, rounds = prepare(btfs, kinds, per_kind, size, sampling, rank, rounds, seed, progress, cache=parts)
    by_kind = db.by_kind
    kinds = list(by_kind)
    _check_config(
        parts / "materials.json", {"materials": [[nm, db.kind_of[nm], matrix_digest(db.mats[nm])] for nm in db.names]}
    )
    kmax = max(sizes)
    res = {"sizes": list(sizes), "rounds": rounds, "n": db.n, "sampling": db.sampling, "rank": rank}

    # 1. error against the number of training materials
    pool_size = len(db.names) - len(kinds)
    counts = sorted({c for c in (1, 2, 3, 4, 6, 8, 12, 16, 21, pool_size) if 1 <= c <= pool_size})
    curve = {c: [] for c in counts}
    for rnd in tqdm(range(rounds), desc="training size", disable=not progress):
        path = parts / f"training-size-r{rnd}.json"
        done = _load_part(path)
        if done is None:
            gen = np.random.default_rng([seed, rnd])  # one stream per round: a resumed round draws the same
            tests = [by_kind[k][rnd] for k in kinds]
            pool = [nm for nm in db.names if nm not in tests]
            done = {}
            for c in counts:
                chosen = list(gen.choice(pool, size=c, replace=False))
                U = _global_basis(db, chosen, kmax, seed)
                errs = [projection_errors(U, db.mats[t], [min(k, U.shape[1]) for k in sizes]) for t in tests]
                done[str(c)] = [float(e) for e in np.mean(errs, axis=0)]
            _save_part(path, done)
        for c in counts:
            curve[c].append(np.asarray(done[str(c)]))
    res["training_size"] = {
        "materials": counts,
        "error": {str(k): [float(np.mean([e[i] for e in curve[c]])) for c in counts] for i, k in enumerate(sizes)},
    }

    # 2. automatic clustering against the hand-made kinds
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    purity, hand_err, auto_err, assignments = [], [], [], []
    for rnd in tqdm(range(rounds), desc="clustering", disable=not progress):
        path = parts / f"clustering-r{rnd}.json"
        done = _load_part(path)
        if done is None:
            tests = {k: by_kind[k][rnd] for k in kinds}
            train = [nm for nm in db.names if nm not in tests.values()]
            D = subspace_distance_matrix([db.models[nm] for nm in train])
            labels = fcluster(linkage(squareform(D, checks=False), "average"), len(kinds), "maxclust")
            clusters = {c: [nm for nm, lab in zip(train, labels) if lab == c] for c in set(labels)}
            cluster_bases = {c: _global_basis(db, members, kmax, seed) for c, members in clusters.items()}
            kind_bases = {k: _global_basis(db, [nm for nm in by_kind[k] if nm != tests[k]], kmax, seed) for k in kinds}
            done = {"purity": cluster_purity(clusters, db.kind_of), "hand": [], "auto": [], "assignments": []}
            for k, t in tests.items():
                B = db.mats[t]
                # nearest cluster subspace at the smallest size: what a user without labels would do
                fit_err = {c: projection_errors(U, B, [min(sizes[0], U.shape[1])])[0] for c, U in cluster_bases.items()}
                best = min(fit_err, key=fit_err.get)
                Uc, Uk = cluster_bases[best], kind_bases[k]
                done["auto"].append([float(e) for e in projection_errors(Uc, B, [min(s, Uc.shape[1]) for s in sizes])])
                done["hand"].append([float(e) for e in projection_errors(Uk, B, [min(s, Uk.shape[1]) for s in sizes])])
                done["assignments"].append({"test": t, "kind": k, "cluster_members": clusters[best]})
            _save_part(path, done)
        purity.append(done["purity"])
        hand_err.extend(done["hand"])
        auto_err.extend(done["auto"])
        assignments.extend(done["assignments"])
    res["clustering"] = {
        "cluster_purity": float(np.mean(purity)),
        "hand_made_error": {str(s): float(v) for s, v in zip(sizes, np.mean(hand_err, axis=0))},
        "automatic_error": {str(s): float(v) for s, v in zip(sizes, np.mean(auto_err, axis=0))},
        "assignments": assignments,
    }

    # 3. spatial scale
    scale = _load_part(parts / "scale.json")
    if scale is None:
        scale = _scale_experiment(db, by_kind, kinds, sizes, kmax, seed)
        _save_part(parts / "scale.json", scale)
    res["scale"] = scale
    res["seconds"] = time.perf_counter() - t0

    figures.save(figures.open_questions(res), out / "open_questions.png")
    rep = Report("linbtf experiment: the paper's open questions")
    rep.paragraph(
        f"{len(db.names)} materials ({', '.join(kinds)}) on {db.sampling}, rank-{rank} log Y fits, {rounds} rounds."
    )
    rep.figure(
        "open_questions.png",
        caption="Left: error against training materials. Middle: automatic clusters "
        "against hand-made kinds. Right: spatial scale.",
    )
    rep.table(
        ["basis size", "hand-made class basis", "automatic cluster basis"],
        [
            [s, res["clustering"]["hand_made_error"][str(s)], res["clustering"]["automatic_error"][str(s)]]
            for s in sizes
        ],
    )
    rep.paragraph(f"Cluster purity against the kinds: {res['clustering']['cluster_purity']:.2f}.")
    rep.table(
        ["downsampling", "rank for 1 % error (per test material)"] + [f"global basis error k={s}" for s in sizes],
        [
            [f"{f}x", str(scale["rank_for_reference"][str(f)])]
            + [scale["global_basis_error"][str(f)][str(s)] for s in sizes]
            for f in scale["factors"]
        ],
    )
    rep.write(out / "report.html")
    _save_part(out / "open_questions.json", res)
    return res
