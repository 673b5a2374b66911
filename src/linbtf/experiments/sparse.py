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

- ``pinv``: eq. (1) with the leading ``ceil(pinv_ratio * s)`` basis vectors
  (an over-determined solve; with the whole basis and s < k it is the
  minimum-norm solution of an under-determined system),
- ``tikhonov``: the whole basis, lambda by generalised cross-validation,
- ``map``: the whole basis, Gaussian prior from its singular values,
  hyper-parameters by marginal likelihood,
- ``patch``: the apparent BTF,
- ``naive``: each missing image copied from the nearest measured pair,

and compared with the full data (relative Frobenius error and PSNR of log Y,
peak = the reference's range). The projection error of the held-out material
onto the whole basis is the floor of the basis methods.

Real part (``psm``): the six objects of ``shared/data/psm`` (one view,
12 lights; the chrome calibration sphere left out), each held out in turn, a
log Y basis (exact, from the Gram matrix) and an apparent BTF trained on the
other five; s of the 12 lights measured, errors over the object's pixels.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..acquisition import sparse as sp
from ..basis import Basis, train, train_gram
from ..errors import AcquisitionError
from ..linalg import psnr
from ..model import fit

__all__ = ["run", "PAPER", "METHODS", "evaluate"]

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
FRACTIONS = (0.02, 0.04, 0.06, 0.10, 0.15, 0.20, 0.30)


def _errors(R: np.ndarray, B: np.ndarray, cols=None) -> dict:
    if cols is not None:
        R, B = R[:, cols], B[:, cols]
    B64 = B.astype(np.float64)
    diff = R.astype(np.float64) - B64
    rel = float(np.linalg.norm(diff) / np.linalg.norm(B64))
    return {"relative_error": rel,
            "psnr_db": float(psnr(float(np.mean(diff**2)), float(B64.max() - B64.min())))}


def evaluate(U: Basis, B: np.ndarray, rows: np.ndarray, *, patch_model=None, shape=None, pinv_ratio=0.5,
             cols=None) -> tuple[dict, dict]:
    """Every method's reconstruction of B from its rows ``rows``, and its errors.

    Parameters
    ----------
    U : Basis
        Whole class basis (log Y).
    B : ndarray, shape (n, m)
        Reference (log Y).
    rows : ndarray of int, shape (s,)
    patch_model : PatchModel, optional
        With ``shape`` (h, w): also the apparent-BTF reconstruction.
    pinv_ratio : float
        The plain solve uses ``ceil(pinv_ratio * s)`` basis vectors (at most k).
    cols : array of int, optional
        Columns the errors are measured over (e.g. an object's mask).

    Returns
    -------
    errors : dict method -> {"relative_error", "psnr_db", ...}
    recon : dict method -> ndarray (n, m)
    """
    s = rows.size
    measured = B[rows]
    errs, recs = {}, {}
    kp = int(min(U.k, max(1, math.ceil(pinv_ratio * s))))
    try:
        R, info = sp.reconstruct(U.truncate(kp), rows, measured, "pinv", return_info=True)
        errs["pinv"] = {**_errors(R, B, cols), "k": kp, "kappa": info["kappa"]}
        recs["pinv"] = R
    except AcquisitionError as exc:
        errs["pinv"] = {"relative_error": None, "psnr_db": None, "k": kp, "error": str(exc)}
    R, info = sp.reconstruct(U, rows, measured, "tikhonov", return_info=True)
    errs["tikhonov"] = {**_errors(R, B, cols), "k": U.k, "lambda": info["lambda"], "rule": "gcv"}
    recs["tikhonov"] = R
    R, info = sp.reconstruct(U, rows, measured, "map", return_info=True)
    errs["map"] = {**_errors(R, B, cols), "k": U.k, "alpha": info["alpha"], "noise_var": info["noise_var"]}
    recs["map"] = R
    if patch_model is not None:
        R = sp.reconstruct_patches(patch_model, rows, measured, shape)
        errs["patch"] = {**_errors(R, B, cols), "clusters": patch_model.clusters,
                         "q": int(max(w.shape[1] for w in patch_model.W))}
        recs["patch"] = R
    R = sp.nearest_fill(U.sampling, rows, measured)
    errs["naive"] = _errors(R, B, cols)
    recs["naive"] = R
    return errs, recs


def _log_y(btf) -> np.ndarray:
    return np.ascontiguousarray(btf.to_color_model("ubo2014").matrix("logY"))


def _texture_figure(panels: dict, shape, pairs, sampling, title: str):
    """Reference and reconstructed log Y textures: one row per (kind, pair), one column per method."""
    from ..report.figures import _plt

    plt = _plt()
    names = ["reference"] + list(next(iter(panels.values()))[1])
    rows = [(kind, p) for kind in panels for p in pairs[kind]]
    fig, axes = plt.subplots(len(rows), len(names), figsize=(1.9 * len(names), 1.95 * len(rows)), squeeze=False)
    for r, (kind, p) in enumerate(rows):
        ref, recs = panels[kind]
        images = [ref[p]] + [recs[nm][p] for nm in names[1:]]
        lo, hi = np.percentile(ref[p], [0.5, 99.5])
        h, w = shape[kind]
        for c, (img, lab) in enumerate(zip(images, names)):
            ax = axes[r, c]
            ax.imshow(np.asarray(img).reshape(h, w), cmap="gray", vmin=lo, vmax=hi, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(lab, fontsize=9)
        s = sampling[kind]
        axes[r, 0].set_ylabel(f"{kind}\nl {np.rad2deg(s.light_theta[p]):.0f}/{np.rad2deg(s.light_phi[p]):.0f} "
                              f"v {np.rad2deg(s.view_theta[p]):.0f}/{np.rad2deg(s.view_phi[p]):.0f}", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _curves_figure(res: dict):
    from ..report.figures import _plt

    plt = _plt()
    groups = list(res["synthetic"]["kinds"])
    has_psm = bool(res.get("psm"))
    ncol = len(groups) + has_psm
    fig, axes = plt.subplots(1, ncol, figsize=(3.3 * ncol, 3.4), squeeze=False, sharey=False)
    styles = {"pinv": "C0-o", "tikhonov": "C1-s", "map": "C2-^", "patch": "C3-D", "naive": "C7--x"}
    panels = [(k, res["synthetic"]["kinds"][k]) for k in groups]
    if has_psm:
        panels.append(("psm (real, mean of 6)", res["psm"]))
    for ax, (label, e) in zip(axes[0], panels):
        fr = np.array(e["fractions"]) * 100
        for mth, st in styles.items():
            if mth in e["curves"]:
                y = np.array([np.nan if v is None else v for v in e["curves"][mth]], dtype=float)
                ax.semilogy(fr, y, st, ms=3, lw=1, label=mth)
        if e.get("projection_error") is not None:
            ax.axhline(e["projection_error"], color="k", ls=":", lw=1, label="basis floor")
        ax.axvline(6, color="0.6", lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("images measured (%)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("relative error (log Y)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _kappa_figure(res: dict):
    from ..report.figures import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.6, 3.4))
    for i, (kind, e) in enumerate(res["synthetic"]["kinds"].items()):
        fr = np.array(e["fractions"]) * 100
        ax.semilogy(fr, e["kappa_greedy"], f"C{i}-", lw=1.2, label=f"{kind} greedy")
        ax.semilogy(fr, e["kappa_random"], f"C{i}:", lw=1.2)
    ax.set_xlabel("images measured (%)")
    ax.set_ylabel("kappa(M U), whole basis")
    ax.set_title("greedy (solid) vs random (dotted) selection", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _figure_pairs(sampling, rows) -> list[int]:
    """Two unmeasured angle pairs: near frontal, and oblique light."""
    measured = set(int(r) for r in rows)
    out = []
    for light, view in (([0.3, 0.2, 0.93], [0.0, 0.0, 1.0]), ([0.8, -0.3, 0.52], [-0.3, 0.2, 0.93])):
        light, view = np.asarray(light), np.asarray(view)
        d = (((sampling.light - light / np.linalg.norm(light)) ** 2).sum(1)
             + ((sampling.view - view / np.linalg.norm(view)) ** 2).sum(1))
        for r in np.argsort(d):
            if int(r) not in measured:
                out.append(int(r))
                break
    return out


def _synthetic(kinds, train_per_kind, size, sampling, basis_size, fractions, candidates, clusters, patch_q,
               pinv_ratio, seed, progress):
    from tqdm.auto import tqdm

    from ..synth import iter_database

    out = {"kinds": {}}
    panels, shapes, samplings, pairs = {}, {}, {}, {}
    fig_fraction = min(fractions, key=lambda f: abs(f - 0.06))
    for kind in tqdm(kinds, desc="kinds", unit="kind", disable=not progress):
        t0 = time.perf_counter()
        mats = list(iter_database([kind], train_per_kind + 1, size, sampling, seed))
        *training, test = mats
        train_B = [_log_y(b) for b in training]
        models = [fit(b, min(basis_size, b.n, b.m), channel="logY", rng=seed) for b in training]
        U = train(models, min(basis_size, sum(m["logY"].rank for m in models)), name=f"{kind}-class")
        B = _log_y(test)
        n = B.shape[0]
        budgets = [max(1, int(round(f * n))) for f in fractions]
        rng = np.random.default_rng(seed)
        order = sp.select(U, max(budgets), "greedy", rng, candidates=candidates)
        patch = sp.train_patches(U, [(b, test.shape) for b in train_B], clusters=clusters, q=patch_q, rng=seed)
        entry = {"train": [b.name for b in training], "test": test.name, "n": n, "m": B.shape[1],
                 "k": U.k, "fractions": list(fractions), "budgets": budgets,
                 "projection_error": float(U.projection_error(B, [U.k])[0]),
                 "kappa_greedy": [], "kappa_random": [], "noise_gain_greedy": [], "results": [],
                 "curves": {m: [] for m in METHODS}, "psnr": {m: [] for m in METHODS}}
        for f, s in zip(fractions, budgets):
            rows = order[:s]
            rand = rng.choice(n, s, replace=False)
            A = np.asarray(U.U[rows], dtype=np.float64)
            entry["kappa_greedy"].append(sp.condition_number(A))
            entry["kappa_random"].append(sp.condition_number(U.U[rand].astype(np.float64)))
            entry["noise_gain_greedy"].append(sp.noise_gain(A))
            errs, recs = evaluate(U, B, rows, patch_model=patch, shape=test.shape, pinv_ratio=pinv_ratio)
            entry["results"].append({"fraction": f, "budget": s, **errs})
            for mth in METHODS:
                entry["curves"][mth].append(errs[mth]["relative_error"])
                entry["psnr"][mth].append(errs[mth]["psnr_db"])
            if f == fig_fraction:
                panels[kind] = (B, recs)
                shapes[kind], samplings[kind] = test.shape, U.sampling
                pairs[kind] = _figure_pairs(U.sampling, rows)
        entry["seconds"] = time.perf_counter() - t0
        out["kinds"][kind] = entry
    return out, (panels, shapes, samplings, pairs, fig_fraction)


def _psm(folder, basis_size, clusters, patch_q, pinv_ratio, seed, progress, crop_step: int = 2):
    """Leave-one-object-out on the psm photographs: s of the 12 lights measured."""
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
        small = Btf(np.ascontiguousarray(cube.reshape(3, btf.n, -1)), btf.sampling, mk.shape, color_model="rgb",
                    name=btf.name)
        full[name], masks[name] = small, mk
    sampling = full[names[0]].sampling
    n = sampling.n
    budgets = list(range(3, n))
    res = {"objects": names, "n": n, "budgets": budgets, "fractions": [b / n for b in budgets],
           "rounds": [], "curves": {m: [] for m in METHODS}, "psnr": {m: [] for m in METHODS},
           "crop_step": crop_step}
    per_round = []
    for test in tqdm(names, desc="psm rounds", unit="object", disable=not progress):
        training = [o for o in names if o != test]
        masked_train = [Btf(_log_y(full[o])[:, masks[o].reshape(-1)], sampling, (1, int(masks[o].sum())),
                            color_model="custom", channels=("logY",), name=o) for o in training]
        k = min(basis_size, n)
        U = train_gram(masked_train, k, channel="logY", color_model="custom", name=f"psm-without-{test}")
        patch = sp.train_patches(U, [(_log_y(full[o]), full[o].shape) for o in training], clusters=clusters,
                                 q=min(patch_q, 9 * budgets[0] // 2), rng=seed)
        B = _log_y(full[test])
        cols = np.flatnonzero(masks[test].reshape(-1))
        order = sp.select(U, max(budgets), "greedy", seed)
        rnd = {"test": test, "train": training, "k": U.k, "rows": order.tolist(),
               "projection_error": float(U.projection_error(B[:, cols], [U.k])[0]), "results": []}
        for s in budgets:
            errs, _ = evaluate(U, B, order[:s], patch_model=patch, shape=full[test].shape, pinv_ratio=pinv_ratio,
                               cols=cols)
            rnd["results"].append({"budget": s, "kappa": sp.condition_number(U.U[order[:s]].astype(np.float64)),
                                   **errs})
        per_round.append(rnd)
    res["rounds"] = per_round
    for mth in METHODS:
        for i in range(len(budgets)):
            vals = [r["results"][i][mth]["relative_error"] for r in per_round]
            ps = [r["results"][i][mth]["psnr_db"] for r in per_round]
            ok = [v for v in vals if v is not None]
            res["curves"][mth].append(float(np.mean(ok)) if len(ok) == len(vals) else None)
            okp = [v for v in ps if v is not None]
            res["psnr"][mth].append(float(np.mean(okp)) if len(okp) == len(ps) else None)
    res["projection_error"] = None  # the basis spans all 12 lights: no floor
    return res


def _default_psm() -> Path | None:
    for cand in (Path("../shared/data/psm"), Path(__file__).resolve().parents[4] / "shared" / "data" / "psm"):
        if (cand / "psmImages" / "lights.txt").is_file():
            return cand
    return None


def run(out: str | os.PathLike, *, kinds=("wood", "leather", "fabric", "specular", "relief"),
        train_per_kind: int = 3, size: int = 24, sampling: str = "ubo2003", basis_size: int = 256,
        fractions=FRACTIONS, candidates: int = 128, clusters: int = 4, patch_q: int = 128,
        pinv_ratio: float = 0.5, psm: str | os.PathLike | None = "auto", seed: int = 0,
        progress: bool = True) -> dict:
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
    basis_size : int
        Class basis size k (capped by the training data).
    fractions : sequence of float
        Fractions of the images measured.
    candidates : int
        Random candidates the greedy selection scores per step.
    clusters, patch_q : int
        Apparent BTF: clusters and model dimension per cluster.
    pinv_ratio : float
        The plain solve uses ``ceil(pinv_ratio * s)`` basis vectors.
    psm : path-like, "auto" or None
        The psm folder; ``"auto"`` looks for ``../shared/data/psm``; None skips it.
    seed : int

    Returns
    -------
    dict
        The content of results.json.
    """
    from ..report import Report, figures

    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fractions = tuple(float(f) for f in fractions)
    synth, (panels, shapes, samplings, pairs, fig_fraction) = _synthetic(
        kinds, train_per_kind, size, sampling, basis_size, fractions, candidates, clusters, patch_q, pinv_ratio,
        seed, progress)
    folder = _default_psm() if psm == "auto" else (Path(psm) if psm else None)
    psm_res = _psm(folder, basis_size, clusters, patch_q, pinv_ratio, seed, progress) if folder else None
    res = {"config": {"kinds": list(kinds), "train_per_kind": train_per_kind, "size": size, "sampling": sampling,
                      "basis_size": basis_size, "fractions": list(fractions), "candidates": candidates,
                      "clusters": clusters, "patch_q": patch_q, "pinv_ratio": pinv_ratio, "seed": seed,
                      "psm": str(folder) if folder else None, "channel": "logY"},
           "synthetic": synth, "psm": psm_res, "paper": PAPER}
    at6 = {}
    for kind, e in synth["kinds"].items():
        i = e["fractions"].index(fig_fraction)
        at6[kind] = {m: e["curves"][m][i] for m in METHODS}
    res["at_figure_fraction"] = {"fraction": fig_fraction, "relative_error": at6}
    res["seconds"] = time.perf_counter() - t_start

    figures.save(_curves_figure(res), out / "error_curves.png")
    figures.save(_kappa_figure(res), out / "kappa.png")
    figures.save(_texture_figure(panels, shapes, pairs, samplings,
                                 f"log Y textures of unmeasured angle pairs, {fig_fraction:.0%} of the images "
                                 "measured"), out / "textures.png")
    rep = Report("linbtf experiment: sparse acquisition (the paper's section 4.1)")
    rep.paragraph(f"Synthetic: kinds {', '.join(kinds)}; per kind {train_per_kind} training materials and one "
                  f"held out, {size} x {size} texels on {sampling}; log Y class bases of up to {basis_size} "
                  f"vectors; greedy selection (kappa, {candidates} random candidates a step). Real: the psm "
                  "photographs, leave one object out.")
    rep.figure("error_curves.png", "Relative log Y error against the fraction of images measured.")
    rep.figure("kappa.png", "Condition number of M U: greedy against random selection.")
    rep.figure("textures.png", f"Reference and reconstructed textures at {fig_fraction:.0%}.")
    rep.table(["kind"] + list(METHODS) + ["basis floor"],
              [[k] + [v if v is not None else "-" for v in at6[k].values()] + [synth["kinds"][k]["projection_error"]]
               for k in at6])
    rep.paragraph("The paper: " + PAPER["claim"], css="note")
    rep.write(out / "report.html")
    with atomic_write(out / "results.json", "w") as fh:
        json.dump(res, fh, indent=1)
    return res
