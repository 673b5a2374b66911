"""Apparent BTFs against the single class basis, fairly tested (issue 17, item 3).

The patch models of den Brok et al. (WSCG 2014) need training data: here
each kind gets ``train_per_kind`` training materials, ``validation_per_kind``
more to choose the number of patch clusters by held-out reconstruction error
(:func:`linbtf.acquisition.sparse.patches.select_patch_model`, separately for every
budget, since the measured rows change the error), and ``tests_per_kind``
held-out test materials. The single class basis (log Y, trained on the same
training materials) reconstructs the tests by MAP with the training
coefficients' prior (:func:`linbtf.experiments.sparse.evaluate`), the paper's
eq. 1; both see the same greedy selection of rows.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from ..synth import KINDS

__all__ = ["run"]


def run(
    out: str | os.PathLike,
    *,
    kinds=tuple(KINDS),
    train_per_kind: int = 8,
    validation_per_kind: int = 2,
    tests_per_kind: int = 2,
    size: int = 16,
    sampling: str = "ubo2003",
    k: int = 128,
    fractions=(0.02, 0.04, 0.06, 0.10),
    clusters=(1, 2, 4, 8),
    patch_q: int = 64,
    candidates: int = 64,
    rng=0,
    progress: bool = True,
    **deprecated,
) -> dict:
    """Run the comparison; write ``patches.json`` and ``report.html`` into ``out``.

    Parameters
    ----------
    kinds : sequence of str
        Synthetic kinds.
    train_per_kind, validation_per_kind, tests_per_kind : int
        Materials per kind that train, choose the cluster count, and are reconstructed.
    size : int
        Texels per side.
    sampling : str
        Sampling preset.
    k : int
        Class basis size (capped by the training data). Formerly
        ``basis_size=`` (still accepted, with a DeprecationWarning).
    fractions : sequence of float
        Fractions of the images measured.
    clusters : sequence of int
        Candidate patch cluster counts.
    patch_q : int
        Dimension of each cluster's affine model.
    candidates : int
        Random candidates the greedy row selection scores per step.
    rng : numpy.random.Generator or int
        Random state (:func:`linbtf.rng.as_generator`): every kind's
        materials, fits, selection and patch clusters draw from the one seed
        :func:`linbtf.rng.seed_of` takes from it, as in
        :func:`linbtf.experiments.sparse.run`. Formerly ``seed=`` (still
        accepted, with a DeprecationWarning).

    Returns
    -------
    dict
        The content of patches.json.
    """
    from tqdm.auto import tqdm

    from .._atomic import atomic_write
    from ..acquisition import sparse as sp
    from ..acquisition.sparse.patches import select_patch_model
    from ..basis import train
    from ..deprecation import renamed_keywords
    from ..errors import ShapeError
    from ..model import fit
    from ..report import Report
    from ..rng import seed_of
    from ..synth import iter_database
    from .sparse import evaluate

    former = renamed_keywords(deprecated, {"basis_size": ("k", None), "seed": ("rng", None)}, "experiments.patches.run")
    basis_size = former["basis_size"] or k
    old_seed = former["seed"]
    seed = seed_of(rng if old_seed is None else old_seed)
    if min(train_per_kind, validation_per_kind, tests_per_kind) < 1:
        raise ShapeError("every kind needs at least one training, one validation and one test material")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = train_per_kind + validation_per_kind + tests_per_kind
    res = {
        "config": {
            "kinds": list(kinds),
            "train_per_kind": train_per_kind,
            "validation_per_kind": validation_per_kind,
            "tests_per_kind": tests_per_kind,
            "size": size,
            "sampling": getattr(sampling, "name", sampling),
            "k": basis_size,
            "fractions": list(fractions),
            "clusters": list(clusters),
            "patch_q": patch_q,
            "candidates": candidates,
            "seed": seed,
        },
        "kinds": {},
    }
    for kind in tqdm(kinds, desc="kinds", unit="kind", disable=not progress):
        mats = list(iter_database(kinds=[kind], per_kind=total, size=size, sampling=sampling, rng=seed))
        logs = [np.ascontiguousarray(b.to_color_model("ubo2014").matrix("logY")) for b in mats]
        shape = mats[0].shape
        training = [(B, shape) for B in logs[:train_per_kind]]
        validation = [(B, shape) for B in logs[train_per_kind : train_per_kind + validation_per_kind]]
        tests = logs[train_per_kind + validation_per_kind :]
        models = [fit(b, min(basis_size, b.n, b.m), channel="logY", rng=seed) for b in mats[:train_per_kind]]
        U = train(models, min(basis_size, sum(m["logY"].rank for m in models)), name=f"{kind}-class")
        prior = sp.coefficient_prior(U, [B for B, _ in training])
        n = logs[0].shape[0]
        budgets = [max(1, int(round(f * n))) for f in fractions]
        order = sp.select(U, max(budgets), method="greedy", rng=np.random.default_rng(seed), candidates=candidates)
        rows_out = []
        for f, s in zip(fractions, budgets):
            rows = order[:s]
            patch, held_out = select_patch_model(
                U, training, validation, rows, clusters=clusters, q=min(patch_q, 9 * s // 2), rng=seed
            )
            per_test = [evaluate(U, B, rows, prior=prior, patch_model=patch, shape=shape)[0] for B in tests]
            entry = {
                "fraction": f,
                "budget": s,
                "chosen_clusters": patch.clusters,
                "held_out_error_by_clusters": {str(c): e for c, e in held_out.items()},
            }
            for method in ("map", "pinv", "patch"):
                vals = [e[method]["relative_error"] for e in per_test]
                entry[method] = None if any(v is None for v in vals) else float(np.mean(vals))
            entry["winner"] = "patch" if entry["patch"] < entry["map"] else "class basis (map)"
            rows_out.append(entry)
        res["kinds"][kind] = {
            "k": U.k,
            "n": n,
            "m": logs[0].shape[1],
            "floor": float(np.mean([U.projection_error(B, [U.k])[0] for B in tests])),
            "results": rows_out,
        }
    res["seconds"] = time.perf_counter() - t0

    rep = Report("linbtf experiment: apparent BTFs against the class basis")
    c = res["config"]
    rep.paragraph(
        f"Per kind {c['train_per_kind']} training, {c['validation_per_kind']} validation and "
        f"{c['tests_per_kind']} test materials, {size} x {size} texels on {c['sampling']}; patch clusters "
        f"chosen from {c['clusters']} by held-out error at each budget; class basis of up to "
        f"{basis_size} vectors, MAP with the training prior. Relative log Y error, mean over the tests."
    )
    table = []
    for kind, e in res["kinds"].items():
        for r in e["results"]:
            table.append(
                [
                    kind,
                    f"{100 * r['fraction']:.0f} % ({r['budget']})",
                    r["map"],
                    r["patch"],
                    r["chosen_clusters"],
                    r["winner"],
                ]
            )
    rep.table(["kind", "images measured", "class basis (MAP)", "apparent BTF", "clusters", "better"], table)
    rep.write(out / "report.html")
    with atomic_write(out / "patches.json", "w") as fh:
        json.dump(res, fh, indent=1)
    return res
