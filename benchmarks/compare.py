"""Coefficient space against brute force on the full-dimensional data (issue 4, part 5).

Run: ``.venv/bin/python benchmarks/compare.py [--per-kind 3 --size 32 --sampling dome2 --k 128]``

A synthetic database (wood, leather, fabric) on a real sampling; a global
basis from rank-256 fits of all but one material per kind; then, timed in the
same run, each operation in coefficient space (k dimensions) and by brute
force on the n-dimensional log Y ABRDFs:

- nearest-neighbour search of 1,000 query ABRDFs across the database (both exact; recall@1 of the
  coefficient-space answer against the full-space one);
- pairwise distances of 2,000 ABRDFs;
- k-means of the database texels (8 clusters, same seed; adjusted Rand index between the two labelings);
- classification, leave one out over every material: nearest class subspace (class bases of k
  vectors from the other materials) against 1-NN voting of its texels over the other materials'
  full-dimensional ABRDFs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _brute_nn(Q: np.ndarray, D: np.ndarray, block: int = 256):
    """Exact nearest neighbours of the rows of Q among the rows of D (float64 distances)."""
    dn = np.einsum("ij,ij->i", D, D, dtype=np.float64)
    idx = np.empty(Q.shape[0], dtype=np.int64)
    for q0 in range(0, Q.shape[0], block):
        q = Q[q0 : q0 + block]
        d2 = dn[None, :] - 2 * (q @ D.T).astype(np.float64)
        idx[q0 : q0 + block] = np.argmin(d2, axis=1)
    return idx


def main() -> None:
    import linbtf
    from linbtf.basis import train
    from linbtf.similarity import AbrdfIndex, classify, pairwise_distances
    from linbtf.linalg import kmeans
    from linbtf.experiments.bases import fit_database
    from _machine import describe

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--per-kind", type=int, default=3)
    p.add_argument("--size", type=int, default=32)
    p.add_argument("--sampling", default="dome2")
    p.add_argument("--k", type=int, default=128)
    p.add_argument("--queries", type=int, default=1000)
    args = p.parse_args()
    print("machine:", describe())
    kinds = ("wood", "leather", "fabric")
    db = fit_database(linbtf.synth.iter_database(kinds=kinds, per_kind=args.per_kind, size=args.size,
                                                 sampling=args.sampling, rng=1),
                      total=len(kinds) * args.per_kind, rank=256, progress=False)
    held_out = {k: v[-1] for k, v in db.by_kind.items()}
    train_names = [nm for nm in db.names if nm not in held_out.values()]

    from linbtf.model import LinearModel

    models = [LinearModel({"logY": db.models[nm]}, linbtf.sampling.preset(args.sampling), (args.size, args.size),
                          name=nm) for nm in train_names]
    basis = train(models, args.k)
    full = np.hstack([db.mats[nm] for nm in train_names])  # (n, M) database ABRDFs, float32
    Dfull = np.ascontiguousarray(full.T)
    queries_full = np.ascontiguousarray(db.mats[held_out["leather"]][:, : args.queries].T)
    rows = []

    # nearest neighbours
    index = AbrdfIndex(basis)
    _, t_build = _timed(lambda: [index.add(db.mats[nm], nm) for nm in train_names])
    Xq = basis.project(db.mats[held_out["leather"]][:, : args.queries])
    (d, mats, tex), t_coef = _timed(lambda: index.query(Xq, top=1))
    nn_full, t_full = _timed(lambda: _brute_nn(queries_full, Dfull))
    offsets = np.cumsum([0] + [db.mats[nm].shape[1] for nm in train_names])
    coef_global = np.array([offsets[train_names.index(m)] + t for m, t in zip(mats[:, 0], tex[:, 0])])
    recall = float(np.mean(coef_global == nn_full))
    rows.append(("nearest ABRDF, %d queries over %d texels" % (args.queries, Dfull.shape[0]), t_coef, t_full,
                 f"recall@1 {recall:.3f}; coding the database {t_build:.2f} s"))

    # pairwise distances
    Xa = basis.project(full[:, :2000])
    _, t_coef = _timed(lambda: pairwise_distances(Xa, Xa))
    _, t_full = _timed(lambda: pairwise_distances(full[:, :2000], full[:, :2000]))
    rows.append(("pairwise distances, 2000 ABRDFs", t_coef, t_full, ""))

    # k-means
    from sklearn.metrics import adjusted_rand_score

    Xall = basis.project(full)
    (_, lab_c), t_coef = _timed(lambda: kmeans(Xall, 8, rng=0))
    (_, lab_f), t_full = _timed(lambda: kmeans(full, 8, rng=0))
    rows.append(("k-means, 8 clusters of %d texels" % full.shape[1], t_coef, t_full,
                 f"ARI between the two {adjusted_rand_score(lab_c, lab_f):.3f}"))

    # classification, leave one out: every material in turn is the unseen one; the class bases and the
    # full-space database are all the other materials (bases trained outside the timing).
    all_models = {nm: LinearModel({"logY": db.models[nm]}, linbtf.sampling.preset(args.sampling),
                                  (args.size, args.size), name=nm) for nm in db.names}
    Dall = np.ascontiguousarray(np.hstack([db.mats[nm] for nm in db.names]).T)
    labels_all = np.concatenate([[db.kind_of[nm]] * db.mats[nm].shape[1] for nm in db.names])
    owner = np.concatenate([[i] * db.mats[nm].shape[1] for i, nm in enumerate(db.names)])
    correct_c = correct_f = 0
    t_coef = t_full = 0.0
    confusion = []
    for i, nm in enumerate(db.names):
        kind = db.kind_of[nm]
        class_bases = {k: train([all_models[o] for o in db.names if o != nm and db.kind_of[o] == k], args.k)
                       for k in kinds}
        (got, _), t = _timed(lambda: classify(db.mats[nm], class_bases))
        t_coef += t
        correct_c += got == kind
        q = np.ascontiguousarray(db.mats[nm][:, ::8].T)
        others = owner != i
        votes, t = _timed(lambda: labels_all[others][_brute_nn(q, Dall[others])])
        t_full += t
        vals, counts = np.unique(votes, return_counts=True)
        correct_f += vals[np.argmax(counts)] == kind
        confusion.append((nm, got, str(vals[np.argmax(counts)])))
    wrong = [f"{nm} as {g}" for nm, g, _ in confusion if g != db.kind_of[nm]]
    rows.append((f"classify {len(db.names)} materials, leave one out", t_coef, t_full,
                 f"correct: subspace {correct_c}/{len(db.names)}, full-space 1-NN vote "
                 f"{correct_f}/{len(db.names)}" + (f"; subspace wrong: {', '.join(wrong)}" if wrong else "")))

    print(f"\n{args.sampling} (n = {db.n}), {args.size} x {args.size} texels per material, basis k = {args.k}\n")
    print("| operation | coefficient space (s) | full dimension (s) | speed-up | agreement |")
    print("|---|---|---|---|---|")
    for name, tc, tf, note in rows:
        print(f"| {name} | {tc:.3f} | {tf:.3f} | {tf / tc:.1f}x | {note} |")


if __name__ == "__main__":
    main()
