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
from pathlib import Path

import numpy as np

from ..basis import merge, projection_errors
from ..color import EPS
from ..errors import ShapeError
from ..model import ChannelModel
from .bases import prepare

__all__ = ["run", "subspace_distance_matrix", "downsample_log_y"]


def subspace_distance_matrix(models: list[ChannelModel], dims: int = 32) -> np.ndarray:
    """Chordal distances ``sqrt(sum sin^2 theta)`` between the materials' leading ``dims`` ABRDF subspaces."""
    Us = [m.U[:, : min(dims, m.rank)].astype(np.float64) for m in models]
    D = np.zeros((len(Us), len(Us)))
    for i in range(len(Us)):
        for j in range(i + 1, len(Us)):
            cos = np.clip(np.linalg.svd(Us[i].T @ Us[j], compute_uv=False), 0, 1)
            D[i, j] = D[j, i] = np.sqrt(np.sum(1 - cos**2))
    return D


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


def run(out: str | os.PathLike, *, btfs=None, kinds=("wood", "leather", "fabric"), per_kind: int = 8, size: int = 32,
        sampling: str = "dome2", rank: int = 256, rounds: int = 4, sizes=(64, 256, 512), seed: int = 0,
        progress: bool = True) -> dict:
    """Run the three experiments; write ``open_questions.json``, figures and ``report.html`` into ``out``.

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
    """
    from tqdm.auto import tqdm

    from .._atomic import atomic_write
    from ..report import Report, figures

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    db, rounds = prepare(btfs, kinds, per_kind, size, sampling, rank, rounds, seed, progress)
    by_kind = db.by_kind
    kinds = list(by_kind)
    kmax = max(sizes)
    gen = np.random.default_rng(seed)
    res = {"sizes": list(sizes), "rounds": rounds, "n": db.n, "sampling": db.sampling, "rank": rank}

    # 1. error against the number of training materials
    pool_size = len(db.names) - len(kinds)
    counts = sorted({c for c in (1, 2, 3, 4, 6, 8, 12, 16, 21, pool_size) if 1 <= c <= pool_size})
    curve = {c: [] for c in counts}
    for rnd in tqdm(range(rounds), desc="training size", disable=not progress):
        tests = [by_kind[k][rnd] for k in kinds]
        pool = [nm for nm in db.names if nm not in tests]
        for c in counts:
            chosen = list(gen.choice(pool, size=c, replace=False))
            U = _global_basis(db, chosen, kmax, seed)
            errs = [projection_errors(U, db.mats[t], [min(k, U.shape[1]) for k in sizes]) for t in tests]
            curve[c].append(np.mean(errs, axis=0))
    res["training_size"] = {"materials": counts,
                            "error": {str(k): [float(np.mean([e[i] for e in curve[c]])) for c in counts]
                                      for i, k in enumerate(sizes)}}

    # 2. automatic clustering against the hand-made kinds
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    purity, hand_err, auto_err, assignments = [], [], [], []
    for rnd in tqdm(range(rounds), desc="clustering", disable=not progress):
        tests = {k: by_kind[k][rnd] for k in kinds}
        train = [nm for nm in db.names if nm not in tests.values()]
        D = subspace_distance_matrix([db.models[nm] for nm in train])
        labels = fcluster(linkage(squareform(D, checks=False), "average"), len(kinds), "maxclust")
        clusters = {c: [nm for nm, lab in zip(train, labels) if lab == c] for c in set(labels)}
        purity.append(sum(max(sum(db.kind_of[nm] == k for nm in members) for k in kinds)
                          for members in clusters.values()) / len(train))
        cluster_bases = {c: _global_basis(db, members, kmax, seed) for c, members in clusters.items()}
        kind_bases = {k: _global_basis(db, [nm for nm in by_kind[k] if nm != tests[k]], kmax, seed) for k in kinds}
        for k, t in tests.items():
            B = db.mats[t]
            # nearest cluster subspace at the smallest size: what a user without labels would do
            fit_err = {c: projection_errors(U, B, [min(sizes[0], U.shape[1])])[0] for c, U in cluster_bases.items()}
            best = min(fit_err, key=fit_err.get)
            Uc, Uk = cluster_bases[best], kind_bases[k]
            auto_err.append(projection_errors(Uc, B, [min(s, Uc.shape[1]) for s in sizes]))
            hand_err.append(projection_errors(Uk, B, [min(s, Uk.shape[1]) for s in sizes]))
            assignments.append({"test": t, "kind": k, "cluster_members": clusters[best]})
    res["clustering"] = {
        "cluster_purity": float(np.mean(purity)),
        "hand_made_error": {str(s): float(v) for s, v in zip(sizes, np.mean(hand_err, axis=0))},
        "automatic_error": {str(s): float(v) for s, v in zip(sizes, np.mean(auto_err, axis=0))},
        "assignments": assignments,
    }

    # 3. spatial scale
    h = w = int(round(np.sqrt(db.mats[db.names[0]].shape[1])))
    scale = {"factors": [], "rank_for_reference": {}, "global_basis_error": {}}
    tests = [by_kind[k][0] for k in kinds]
    U = _global_basis(db, [nm for nm in db.names if nm not in tests], kmax, seed)
    from ..linalg import rank_for_error, truncated_svd

    for f in (1, 2, 4):
        if h % f or (h // f) * (w // f) < 4:
            continue
        scale["factors"].append(f)
        ranks, errs = [], []
        for t in tests:
            Bf = db.mats[t] if f == 1 else downsample_log_y(db.mats[t], (h, w), f)
            r = min(Bf.shape)
            spec = truncated_svd(Bf, r, "exact").spectrum
            ranks.append(rank_for_error(spec, float(np.sum(spec.astype(np.float64) ** 2)), 0.01))
            errs.append(projection_errors(U, Bf, [min(s, U.shape[1]) for s in sizes]))
        scale["rank_for_reference"][str(f)] = [int(r) for r in ranks]
        scale["global_basis_error"][str(f)] = {str(s): float(v) for s, v in zip(sizes, np.mean(errs, axis=0))}
    scale["target_error"] = 0.01
    scale["test_materials"] = tests
    res["scale"] = scale
    res["seconds"] = time.perf_counter() - t0

    figures.save(figures.open_questions(res), out / "open_questions.png")
    rep = Report("linbtf experiment: the paper's open questions")
    rep.paragraph(f"{len(db.names)} materials ({', '.join(kinds)}) on {db.sampling}, rank-{rank} log Y fits, "
                  f"{rounds} rounds.")
    rep.figure("open_questions.png", "Left: error against training materials. Middle: automatic clusters "
                                     "against hand-made kinds. Right: spatial scale.")
    rep.table(["basis size", "hand-made class basis", "automatic cluster basis"],
              [[s, res["clustering"]["hand_made_error"][str(s)], res["clustering"]["automatic_error"][str(s)]]
               for s in sizes])
    rep.paragraph(f"Cluster purity against the kinds: {res['clustering']['cluster_purity']:.2f}.")
    rep.table(["downsampling", "rank for 1 % error (per test material)"] +
              [f"global basis error k={s}" for s in sizes],
              [[f"{f}x", str(scale["rank_for_reference"][str(f)])] +
               [scale["global_basis_error"][str(f)][str(s)] for s in sizes] for f in scale["factors"]])
    rep.write(out / "report.html")
    with atomic_write(out / "open_questions.json", "w") as fh:
        json.dump(res, fh, indent=1)
    return res
