"""Sparse acquisition (den Brok et al. 2015, section 4.1): error against the fraction of images measured.

Protocol, synthetic part: for each material kind (wood, leather, fabric and
the stress kinds specular and relief), ``train_per_kind`` materials train a
class basis of log Y (per-material truncated SVDs merged, :func:`linbtf.basis.train`)
and an apparent BTF (3 x 3 patch clusters, :func:`~linbtf.acquisition.sparse.train_patches`);
one further material of the kind is held out. The angle pairs to measure are
chosen once per kind by the greedy condition-number algorithm (Matusik et al.
2003) on the class basis, scoring ``candidates`` random candidates a step;
the selection for each smaller budget is its prefix. For each fraction of
measured images the held-out material is reconstructed by

- ``pinv``: eq. (1) on the leading basis vectors, as many as the least
  expected error under the training prior asks for (``k="risk"``),
- ``tikhonov``: the whole basis, lambda by generalised cross-validation,
- ``map``: the whole basis, Gaussian prior of the training coefficients,
  its scale and the noise by marginal likelihood,

every basis method centred on the mean coefficients of the training data
(:func:`~linbtf.acquisition.sparse.coefficient_prior`),
- ``patch``: the apparent BTF,
- ``naive``: each missing image copied from the nearest measured pair,

and compared with the full data (relative Frobenius error and PSNR of log Y,
peak = the reference's range). The projection error of the held-out material
onto the whole basis is the floor of the basis methods.

Real part (``psm``): the six objects of ``shared/data/psm`` (one view,
12 lights; the chrome calibration sphere left out), each held out in turn, a
log Y basis (exact, from the Gram matrix) and an apparent BTF trained on the
other five; s of the 12 lights measured, errors over the object's pixels.
``rti-lion`` (``shared/data/rti-lion``, one view, 240 lights): a random half
of the pixels trains the basis, the other half is reconstructed. On both the
one-view baselines of RTI are fitted from the same measured lights: PTM
(Malzbender et al. 2001) and hemispherical harmonics of orders 2 and 3. On
the one-view sets every budget gets its own plan (greedy on the first
min(s, k) vectors).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..acquisition import sparse as sp
from ..basis import Basis, train, train_gram
from ..deprecation import renamed_keywords
from ..errors import AcquisitionError, ArgumentError
from ..linalg import psnr
from ..linalg.metrics import relative_difference
from ..model import fit
from ..rng import as_generator, seed_of
from ..synth import KINDS

__all__ = ["run", "PAPER", "METHODS", "evaluate", "kind_setup", "psm_part", "rti_part"]

#: What the paper reports (section 4.1), for the side-by-side in the results.
PAPER = {
    "data": "the UBO2014 database (Weinmann et al. 2014), Dome I, 151 x 151 pairs",
    "method": "apparent BTFs (models of clusters of 3 x 3 patches), selection after Matusik et al. 2003",
    "claim": "performs well for many simple (processed wood) to moderately complex materials (leather) "
    "with as little as 6 % of the images; breaks down for very specular materials (wall tiles) "
    "and materials with significant surface structure (carpet)",
    "plain_abrdf_basis": "without regularisation, Matusik et al.'s method needs inconveniently many images "
    "with ABRDF bases",
}

METHODS = ("pinv", "tikhonov", "map", "patch", "naive")
#: The one-view baselines (psm, rti-lion): PTM and hemispherical harmonics of orders 2 and 3.
BASELINES = ("ptm", "hsh2", "hsh3")
FRACTIONS = (0.02, 0.04, 0.06, 0.10, 0.15, 0.20, 0.30)


def _errors(R: np.ndarray, B: np.ndarray, cols=None) -> dict:
    if cols is not None:
        R, B = R[:, cols], B[:, cols]
    B64 = B.astype(np.float64)
    diff = R.astype(np.float64) - B64
    return {
        "relative_error": relative_difference(B64, R),
        "psnr_db": float(psnr(float(np.mean(diff**2)), float(B64.max() - B64.min()))),
    }


def evaluate(
    U: Basis,
    B: np.ndarray,
    rows: np.ndarray,
    *,
    prior=None,
    patch_model=None,
    shape=None,
    cols=None,
    baselines: bool = False,
) -> tuple[dict, dict]:
    """Every method's reconstruction of B from its rows ``rows``, and its errors.

    Parameters
    ----------
    U : Basis
        Whole class basis (log Y).
    B : ndarray, shape (n, m)
        Reference (log Y).
    rows : ndarray of int, shape (s,)
    prior : (mean, var), optional
        Coefficient prior of the training data (:func:`~linbtf.acquisition.sparse.coefficient_prior`);
        every basis method is centred on its mean.
    patch_model : PatchModel, optional
        With ``shape`` (h, w): also the apparent-BTF reconstruction.
    cols : array of int, optional
        The columns that count (e.g. an object's mask): the per-texel methods
        reconstruct only these, the patch models the whole grid; errors over these.
    baselines : bool
        Also PTM and HSH of orders 2 and 3 (one-view data), where the
        measured lights determine them.

    Returns
    -------
    errors : dict method -> {"relative_error", "psnr_db", ...}
    recon : dict method -> ndarray (n, m), or (n, len(cols)) for the per-texel methods with ``cols``
    """
    # the per-texel methods see only the measured columns (an object's pixels): their parameter rules
    # (GCV, marginal likelihood, risk) must not be driven by a background; the patch models need the grid
    Bc = B if cols is None else B[:, cols]
    measured = Bc[rows]
    errs, recs = {}, {}
    opts = {} if prior is None else {"prior_mean": prior[0], "prior_var": prior[1]}
    try:
        R, info = sp.reconstruct(U, rows, measured, method="pinv", k="risk", return_info=True, **opts)
        errs["pinv"] = {**_errors(R, Bc), "k": info["basis_size"], "kappa": info["kappa"]}
        recs["pinv"] = R
    except AcquisitionError as exc:
        errs["pinv"] = {"relative_error": None, "psnr_db": None, "error": str(exc)}
    R, info = sp.reconstruct(U, rows, measured, method="tikhonov", return_info=True, **opts)
    errs["tikhonov"] = {**_errors(R, Bc), "k": U.k, "lambda": info["lambda"], "rule": "gcv"}
    recs["tikhonov"] = R
    R, info = sp.reconstruct(U, rows, measured, method="map", return_info=True, **opts)
    errs["map"] = {**_errors(R, Bc), "k": U.k, "alpha": info["alpha"], "noise_var": info["noise_var"]}
    recs["map"] = R
    if patch_model is not None:
        R = sp.reconstruct_patches(patch_model, rows, B[rows], shape)
        errs["patch"] = {
            **_errors(R, B, cols),
            "clusters": patch_model.clusters,
            "q": int(max(w.shape[1] for w in patch_model.W)),
        }
        recs["patch"] = R
    R = sp.nearest_fill(U.sampling, rows, measured)
    errs["naive"] = _errors(R, Bc)
    recs["naive"] = R
    if baselines:
        for name, fill in (
            ("ptm", sp.ptm_fill),
            ("hsh2", lambda *a: sp.hsh_fill(*a, order=2)),
            ("hsh3", lambda *a: sp.hsh_fill(*a, order=3)),
        ):
            try:
                R = fill(U.sampling, rows, measured)
            except AcquisitionError as exc:  # fewer lights than coefficients
                errs[name] = {"relative_error": None, "psnr_db": None, "error": str(exc)}
                continue
            errs[name] = _errors(R, Bc)
            recs[name] = R
    return errs, recs


def _collect(entry: dict, errs: dict) -> None:
    for mth, e in errs.items():
        entry["curves"].setdefault(mth, []).append(e["relative_error"])
        entry["psnr"].setdefault(mth, []).append(e["psnr_db"])


def _log_y(btf) -> np.ndarray:
    return np.ascontiguousarray(btf.to_color_model("ubo2014").matrix("logY"))


def kind_setup(
    kind: str,
    *,
    train_per_kind: int,
    size: int,
    sampling,
    k: int,
    fractions,
    candidates: int,
    seed: int,
    rng: np.random.Generator,
):
    """One kind of the synthetic protocol: materials, class basis, budgets, greedy rows and prior.

    ``train_per_kind`` materials of ``kind`` train a log Y class basis of up
    to ``k`` vectors and one more is held out; the greedy selection (which
    draws from ``rng``) orders the rows for the largest budget, and the
    training coefficients give the prior. :func:`run` and
    ``results/highlights.py`` share it, so both score the same reconstructions.

    Returns
    -------
    training : list of Btf
    train_B : list of ndarray (n, m)
        The training materials' log Y.
    test : Btf
    U : Basis
    B : ndarray, shape (n, m)
        The held-out material's log Y.
    budgets : list of int
        Images measured at each fraction.
    order : ndarray of int
        Greedy rows for the largest budget (each smaller budget takes a prefix).
    prior : (mean, var)
    """
    from ..synth import iter_database

    mats = list(iter_database(kinds=[kind], per_kind=train_per_kind + 1, size=size, sampling=sampling, rng=seed))
    *training, test = mats
    train_B = [_log_y(b) for b in training]
    models = [fit(b, min(k, b.n, b.m), channel="logY", rng=seed) for b in training]
    U = train(models, min(k, sum(m["logY"].rank for m in models)), name=f"{kind}-class")
    B = _log_y(test)
    budgets = [max(1, int(round(f * B.shape[0]))) for f in fractions]
    order = sp.select(U, max(budgets), method="greedy", rng=rng, candidates=candidates)
    return training, train_B, test, U, B, budgets, order, sp.coefficient_prior(U, train_B)


def _synthetic(
    kinds, train_per_kind, size, sampling, basis_size, fractions, candidates, clusters, patch_q, seed, progress
):
    from tqdm.auto import tqdm

    from ..report import sparse as sparse_figures

    out = {"kinds": {}}
    panels, shapes, samplings, pairs = {}, {}, {}, {}
    fig_fraction = min(fractions, key=lambda f: abs(f - 0.06))
    for kind in tqdm(kinds, desc="kinds", unit="kind", disable=not progress):
        t0 = time.perf_counter()
        gen = as_generator(seed)
        training, train_B, test, U, B, budgets, order, prior = kind_setup(
            kind,
            train_per_kind=train_per_kind,
            size=size,
            sampling=sampling,
            k=basis_size,
            fractions=fractions,
            candidates=candidates,
            seed=seed,
            rng=gen,
        )
        n = B.shape[0]
        patch = sp.train_patches(U, [(b, test.shape) for b in train_B], clusters=clusters, q=patch_q, rng=seed)
        entry = {
            "train": [b.name for b in training],
            "test": test.name,
            "n": n,
            "m": B.shape[1],
            "k": U.k,
            "fractions": list(fractions),
            "budgets": budgets,
            "projection_error": float(U.projection_error(B, [U.k])[0]),
            "kappa_greedy": [],
            "kappa_random": [],
            "noise_gain_greedy": [],
            "results": [],
            "curves": {},
            "psnr": {},
        }
        for f, s in zip(fractions, budgets):
            rows = order[:s]
            rand = gen.choice(n, s, replace=False)
            A = np.asarray(U.U[rows], dtype=np.float64)
            entry["kappa_greedy"].append(sp.condition_number(A))
            entry["kappa_random"].append(sp.condition_number(U.U[rand].astype(np.float64)))
            entry["noise_gain_greedy"].append(sp.noise_gain(A))
            errs, recs = evaluate(U, B, rows, prior=prior, patch_model=patch, shape=test.shape)
            entry["results"].append({"fraction": f, "budget": s, **errs})
            _collect(entry, errs)
            if f == fig_fraction:
                panels[kind] = (B, recs)
                shapes[kind], samplings[kind] = test.shape, U.sampling
                pairs[kind] = sparse_figures.figure_pairs(U.sampling, rows)
        entry["seconds"] = time.perf_counter() - t0
        out["kinds"][kind] = entry
    return out, (panels, shapes, samplings, pairs, fig_fraction)


def _selection(U: Basis, s: int, seed: int) -> np.ndarray:
    """The rows of a plan for s images: greedy on the first min(s, k) vectors (kappa means nothing for s < k)."""
    return sp.plan_acquisition(U, s, method="greedy", rng=seed).rows


def _single_view(name, U, B, cols, prior, budgets, seed, *, patch=None, shape=None) -> dict:
    """One held-out set of a one-view source: every budget, every method and baseline."""
    rnd = {"test": name, "k": U.k, "projection_error": float(U.projection_error(B[:, cols], [U.k])[0]), "results": []}
    for s in budgets:
        rows = _selection(U, s, seed)
        errs, _ = evaluate(U, B, rows, prior=prior, patch_model=patch, shape=shape, cols=cols, baselines=True)
        rnd["results"].append(
            {
                "budget": s,
                "rows": rows.tolist(),
                "kappa": sp.condition_number(U.U[rows, : min(s, U.k)].astype(np.float64)),
                **errs,
            }
        )
    return rnd


def _mean_curves(res: dict, per_round: list) -> None:
    """Mean over rounds per budget; None where a method failed in some round."""
    res["curves"], res["psnr"] = {}, {}
    methods = [m for m in per_round[0]["results"][0] if isinstance(per_round[0]["results"][0][m], dict)]
    for mth in methods:
        for key, field in (("curves", "relative_error"), ("psnr", "psnr_db")):
            out = []
            for i in range(len(res["budgets"])):
                vals = [r["results"][i][mth][field] for r in per_round]
                out.append(float(np.mean(vals)) if all(v is not None for v in vals) else None)
            res[key][mth] = out


def psm_part(
    folder, *, k: int = 256, clusters: int = 4, patch_q: int = 128, rng=0, progress: bool = False, crop_step: int = 2
) -> dict:
    """Leave-one-object-out on the psm photographs: s of the 12 lights measured (the experiment's real part).

    Parameters
    ----------
    folder : path-like
        The psm folder (:func:`linbtf.io.psm.default_folder`).
    k : int
        Basis size (capped by the 12 lights).
    clusters, patch_q : int
        Apparent BTF: clusters and model dimension per cluster.
    rng : numpy.random.Generator or int
        Random state (:func:`linbtf.rng.as_generator`).
    progress : bool
    crop_step : int
        Every ``crop_step``-th pixel of the object's box.

    Returns
    -------
    dict
        ``budgets``, ``curves`` and ``psnr`` (method -> mean over the rounds
        per budget) and ``rounds`` (each held-out object's results).
    """
    seed = seed_of(rng)
    basis_size = k
    from tqdm.auto import tqdm

    from ..btf import Btf
    from ..io import load_psm, psm_objects

    names = [o for o in psm_objects(folder) if o != "chrome"]
    full, masks = {}, {}
    for name in tqdm(names, desc="load psm", unit="object", disable=not progress):
        btf = load_psm(folder, name, masked=False)
        mask = np.asarray(btf.meta["mask"], dtype=bool)
        ys, xs = np.nonzero(mask)
        # crop to the object's box, every crop_step-th pixel (patches stay 3 x 3 neighbourhoods of the grid)
        y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
        H, W = btf.shape
        cube = btf.data.reshape(3, btf.n, H, W)[:, :, y0:y1:crop_step, x0:x1:crop_step]
        mk = mask[y0:y1:crop_step, x0:x1:crop_step]
        small = Btf(
            np.ascontiguousarray(cube.reshape(3, btf.n, -1)), btf.sampling, mk.shape, color_model="rgb", name=btf.name
        )
        full[name], masks[name] = small, mk
    sampling = full[names[0]].sampling
    n = sampling.n
    budgets = list(range(3, n))
    res = {"objects": names, "n": n, "budgets": budgets, "fractions": [b / n for b in budgets], "crop_step": crop_step}
    per_round = []
    for test in tqdm(names, desc="psm rounds", unit="object", disable=not progress):
        training = [o for o in names if o != test]
        train_B = [_log_y(full[o])[:, masks[o].reshape(-1)] for o in training]
        masked_train = [
            Btf(b, sampling, (1, b.shape[1]), color_model="custom", channels=("logY",), name=o)
            for o, b in zip(training, train_B)
        ]
        k = min(basis_size, n)
        U = train_gram(masked_train, k, channel="logY", color_model="custom", name=f"psm-without-{test}")
        patch = sp.train_patches(
            U,
            [(_log_y(full[o]), full[o].shape) for o in training],
            clusters=clusters,
            q=min(patch_q, 9 * budgets[0] // 2),
            rng=seed,
        )
        B = _log_y(full[test])
        cols = np.flatnonzero(masks[test].reshape(-1))
        rnd = _single_view(
            test, U, B, cols, sp.coefficient_prior(U, train_B), budgets, seed, patch=patch, shape=full[test].shape
        )
        rnd["train"] = training
        per_round.append(rnd)
    res["rounds"] = per_round
    _mean_curves(res, per_round)
    res["projection_error"] = None  # the basis spans all 12 lights: no floor
    return res


#: Measured lights of the rti-lion part (of its 240).
LION_BUDGETS = (3, 4, 5, 6, 8, 9, 12, 16, 24, 32, 48, 64)


def rti_part(folder, *, k: int = 256, rng=0, budgets=LION_BUDGETS) -> dict:
    """An RTI capture (``shared/data/rti-lion``): a random half of the pixels trains the basis, the other half
    is reconstructed from ``s`` of its lights, for every ``s`` in ``budgets``.

    Parameters
    ----------
    folder : path-like
        A folder :func:`linbtf.io.import_photographs` reads (the RTI ``.lp`` layout).
    k : int
        Basis size (capped by the lights and the training pixels).
    rng : numpy.random.Generator or int
        Random state of the pixel split (:func:`linbtf.rng.as_generator`).
    budgets : sequence of int
        Measured lights (those above the capture's count are left out).

    Returns
    -------
    dict
        As :func:`psm_part`, with one round.
    """
    seed = seed_of(rng)
    basis_size = k
    from ..io.photographs import import_photographs

    btf = import_photographs(folder)  # the RTI .lp layout, sRGB decoded as `linbtf import` reads it
    B = _log_y(btf)
    perm = as_generator(seed).permutation(B.shape[1])
    train_cols, test_cols = np.sort(perm[: perm.size // 2]), np.sort(perm[perm.size // 2 :])
    from ..btf import Btf

    train = Btf(
        np.ascontiguousarray(B[:, train_cols])[None],
        btf.sampling,
        (1, train_cols.size),
        color_model="custom",
        channels=("logY",),
        name="rti-lion-train",
    )
    k = min(basis_size, btf.n, train_cols.size)
    U = train_gram([train], k, channel="logY", color_model="custom", name="rti-lion-half")
    prior = sp.coefficient_prior(U, [B[:, train_cols]])
    budgets = [b for b in budgets if b <= btf.n]
    rnd = _single_view("rti-lion", U, B, test_cols, prior, budgets, seed)
    res = {
        "n": btf.n,
        "pixels": int(B.shape[1]),
        "train_pixels": int(train_cols.size),
        "k": U.k,
        "budgets": budgets,
        "fractions": [b / btf.n for b in budgets],
        "rounds": [rnd],
        "projection_error": rnd["projection_error"],
    }
    _mean_curves(res, [rnd])
    return res


def _table_at(res: dict, budgets=(6, 9, 12)) -> dict:
    """Relative errors at the README's budgets: budget -> method -> value.

    A budget above the largest measured one stands for that one (psm: 12 lights, so 11 leave one to fill in).
    """
    out = {}
    for b in dict.fromkeys(min(b, max(res["budgets"])) for b in budgets):
        if b in res["budgets"]:
            i = res["budgets"].index(b)
            out[str(b)] = {m: v[i] for m, v in res["curves"].items()}
    return out


def run(
    out: str | os.PathLike,
    *,
    kinds=tuple(KINDS),
    train_per_kind: int = 3,
    size: int = 24,
    sampling: str = "ubo2003",
    k: int = 256,
    fractions=FRACTIONS,
    candidates: int = 128,
    clusters: int = 4,
    patch_q: int = 128,
    psm: str | os.PathLike | None = "auto",
    rti: str | os.PathLike | None = "auto",
    rng=0,
    workers: int = 1,
    progress: bool = True,
    **deprecated,
) -> dict:
    """Run the experiment; write ``results.json``, figures and ``report.html`` into ``out``.

    Parameters
    ----------
    out : path-like
    kinds : sequence of str
        Synthetic kinds (default all five, with the stress kinds).
    train_per_kind : int
        Training materials per kind (one more is rendered and held out).
    size : int
        Texels per side.
    sampling : str
        Sampling preset (default ``ubo2003``, 6,561 pairs).
    k : int
        Class basis size (capped by the training data). Formerly
        ``basis_size=`` (still accepted, with a DeprecationWarning).
    fractions : sequence of float
        Fractions of the images measured.
    candidates : int
        Random candidates the greedy selection scores per step.
    clusters, patch_q : int
        Apparent BTF: clusters and model dimension per cluster.
    psm : path-like, "auto" or None
        The psm folder; ``"auto"``: :func:`linbtf.io.psm.default_folder` (``psm`` in
        ``$LINBTF_DATA``); None skips it.
    rti : path-like, "auto" or None
        An RTI ``.lp`` folder; ``"auto"``: ``rti-lion`` in ``$LINBTF_DATA``
        (:func:`linbtf.io.psm.find_shared_data`) if there; None skips it.
    rng : numpy.random.Generator or int
        Random state (:func:`linbtf.rng.as_generator`): the synthetic
        database, the fits, the selections' candidates and the rti-lion split.
        Formerly ``seed=`` (still accepted, with a DeprecationWarning).
    workers : int
        Processes that run the independent parts (each kind, psm, rti-lion)
        side by side; the results are the same for any number.
    progress : bool

    Returns
    -------
    dict
        The content of results.json.
    """
    from ..io.psm import default_folder, find_shared_data
    from ..report import Report, figures
    from ..report import sparse as sparse_figures

    former = renamed_keywords(deprecated, {"basis_size": ("k", None), "seed": ("rng", None)}, "experiments.sparse.run")
    k = former["basis_size"] or k
    old_seed = former["seed"]
    rng = rng if old_seed is None else old_seed
    seed = seed_of(rng)
    basis_size = k
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fractions = tuple(float(f) for f in fractions)
    folder = default_folder() if psm == "auto" else (Path(psm) if psm else None)
    rti_folder = find_shared_data("rti-lion", "dirs.lp") if rti == "auto" else (Path(rti) if rti else None)
    # The parts are independent: each kind (seeded alike), psm and rti-lion; a Generator gives each real-data
    # part a seed drawn here, in this order, so that every number is the same with any number of workers.
    part_rng = [rng, rng] if isinstance(rng, (int, np.integer)) else [seed_of(rng), seed_of(rng)]
    tasks = [
        (
            _synthetic,
            (
                [kind],
                train_per_kind,
                size,
                sampling,
                basis_size,
                fractions,
                candidates,
                clusters,
                patch_q,
                seed,
                progress and workers == 1,
            ),
            {},
        )
        for kind in kinds
    ]
    if folder:
        tasks.append(
            (
                psm_part,
                (folder,),
                {
                    "k": basis_size,
                    "clusters": clusters,
                    "patch_q": patch_q,
                    "rng": part_rng[0],
                    "progress": progress and workers == 1,
                },
            )
        )
    if rti_folder:
        tasks.append((rti_part, (rti_folder,), {"k": basis_size, "rng": part_rng[1]}))
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ArgumentError(f"workers must be an integer >= 1, got {workers!r}")
    if workers == 1:
        done = [fn(*args, **kw) for fn, args, kw in tasks]
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(
            max_workers=min(workers, len(tasks)), mp_context=multiprocessing.get_context("spawn")
        ) as pool:
            futures = [pool.submit(fn, *args, **kw) for fn, args, kw in tasks]
            done = [f.result() for f in futures]
    synth, panels, shapes, samplings, pairs = {"kinds": {}}, {}, {}, {}, {}
    fig_fraction = min(fractions, key=lambda f: abs(f - 0.06))  # as _synthetic picks it
    for part, (panel, shape, samp, pair, _) in done[: len(kinds)]:
        synth["kinds"].update(part["kinds"])
        panels.update(panel), shapes.update(shape), samplings.update(samp), pairs.update(pair)
    psm_res = done[len(kinds)] if folder else None
    rti_res = done[-1] if rti_folder else None
    res = {
        "config": {
            "kinds": list(kinds),
            "train_per_kind": train_per_kind,
            "size": size,
            "sampling": sampling,
            "basis_size": basis_size,
            "fractions": list(fractions),
            "candidates": candidates,
            "clusters": clusters,
            "patch_q": patch_q,
            "pinv_basis_size": "risk",
            "rng": rng if isinstance(rng, (int, np.integer)) else type(rng).__name__,
            "seed": seed,
            "psm": str(folder) if folder else None,
            "rti": str(rti_folder) if rti_folder else None,
            "channel": "logY",
            "prior": "mean and variance of the training coefficients",
        },
        "synthetic": synth,
        "psm": psm_res,
        "rti_lion": rti_res,
        "paper": PAPER,
    }
    at6 = {}
    for kind, e in synth["kinds"].items():
        i = e["fractions"].index(fig_fraction)
        at6[kind] = {m: e["curves"][m][i] for m in METHODS}
    res["at_figure_fraction"] = {"fraction": fig_fraction, "relative_error": at6}
    res["single_view_table"] = {name: _table_at(r) for name, r in (("psm", psm_res), ("rti_lion", rti_res)) if r}
    res["seconds"] = time.perf_counter() - t_start

    figures.save(sparse_figures.curves_figure(res), out / "error_curves.png")
    figures.save(sparse_figures.kappa_figure(res), out / "kappa.png")
    figures.save(
        sparse_figures.texture_figure(
            panels,
            shapes,
            pairs,
            samplings,
            f"log Y textures of unmeasured angle pairs, {fig_fraction:.0%} of the images measured",
        ),
        out / "textures.png",
    )
    rep = Report("linbtf experiment: sparse acquisition (the paper's section 4.1)")
    rep.paragraph(
        f"Synthetic: kinds {', '.join(kinds)}; per kind {train_per_kind} training materials and one "
        f"held out, {size} x {size} texels on {sampling}; log Y class bases of up to {basis_size} "
        f"vectors; greedy selection (kappa, {candidates} random candidates a step). Real: the psm "
        "photographs, leave one object out; rti-lion, half the pixels train, half are reconstructed. "
        "Every basis method is centred on the training data's mean coefficients."
    )
    rep.figure("error_curves.png", caption="Relative log Y error against the fraction of images measured.")
    rep.figure("kappa.png", caption="Condition number of M U: greedy against random selection.")
    rep.figure("textures.png", caption=f"Reference and reconstructed textures at {fig_fraction:.0%}.")
    rep.table(
        ["kind"] + list(METHODS) + ["basis floor"],
        [
            [k] + [v if v is not None else "-" for v in at6[k].values()] + [synth["kinds"][k]["projection_error"]]
            for k in at6
        ],
    )
    for name, table in res["single_view_table"].items():
        methods = ("pinv", "tikhonov", "map", "naive") + BASELINES
        rep.paragraph(f"{name}: relative log Y error at 6, 9 and 12 measured lights.")
        rep.table(
            ["lights"] + list(methods),
            [[b] + [("-" if row.get(m) is None else row[m]) for m in methods] for b, row in table.items()],
        )
    rep.paragraph("The paper: " + PAPER["claim"], css="note")
    rep.write(out / "report.html")
    with atomic_write(out / "results.json", "w") as fh:
        json.dump(res, fh, indent=1)
    return res
