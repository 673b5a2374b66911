"""Continuous angle against the peers, in one run.

    .venv/bin/python benchmarks/angular.py [--out benchmarks/results/angular.json]

Cases
-----
``rti-lion``
    the 240 photographs of /work/shared/data/rti-lion, every 5th light held out (``every:5``);
``psm-<object>``
    each of buddha, cat, gray, horse, owl, rock of /work/shared/data/psm (12 lights), leave one
    light out (``loo``: 12 folds);
``synth-<kind>-<sampling>``
    ``linbtf.synth.material`` leather on ``ubo2003`` and fabric on ``dome1`` (8 x 8 texels, seed 0),
    ``random:0.2`` of the (light, view) pairs held out. For time the samplings are cut to a subset of
    their views (every 8th of ubo2003's 81, every 19th of dome1's 151, all lights of each view):
    rendering ``smooth`` costs its model's construction (the leave-one-out choice per view),
    whatever the texel count: measured 2026-12-19 (a474a22, 2 shared cores), the held-out pairs of
    one rank-9 fit took 0.4 s per view of the ubo2003 cut and 6.7 s per view of the dome1 cut.
    For these the model's relative error at measured (training) pairs is reported beside the
    held-out one (target: held-out <= 1.1 x measured).

Methods (all on the same split, measured by :mod:`linbtf.workflows.evaluate`: PSNR in 8-bit
sRGB, SSIM, bytes per pixel with the basis counted):

* the model at rank 9 in ``rgb`` and ``ubo2014``, rendered ``smooth`` and ``interpolate``;
* the per-channel ``ubo2014`` allocation with ``smooth``: 21/1/1 on the lion, 11/1/1 on psm
  (11 = all training rows);
* the rank-9 ``rgb`` model with each eigen-ABRDF a hemispherical-harmonics function of the light
  (orders 2 and 3, least squares; ``hsh2`` / ``hsh3`` after the model's name), the third candidate
  representation of the angular side beside ``smooth`` and ``interpolate``; one-view data only;
* the baselines ``ptm``, ``hsh2``, ``hsh3`` (one-view data only), ``nearest``, ``knn``;
* ``pca-rbf k=9`` and ``pca-rbf k=27``: PCA + RBF as Relight builds it (below), one-view data only;
* ``neural-rti``: the NeuralRTI autoencoder (Dulecha et al. 2020; ``benchmarks/_neural_rti.py`` states
  our reading, architecture and training budget), trained once per held-out split, one-view data only;
  it needs torch (optional: without it the script prints that neural-rti is skipped).

PCA + RBF, our reading of Ponchio, Corsini & Scopigno 2018 ("Relight", the ``rbf`` basis)
------------------------------------------------------------------------------------------
Each pixel is the vector of its 3 x n_train values (RGB of every training image, in the images'
stored sRGB encoding, as Relight reads the JPEGs: here linear values clipped to [0, 1] and
sRGB-encoded). PCA over the pixels: the mean vector and the first k eigenvectors of the covariance
(3 n_train x 3 n_train); each pixel keeps k coefficients. At a query light l the mean and each
eigenvector, seen as a function of the training light for each colour channel, are interpolated
with normalised Gaussian radial weights over the measured lights,
``w_i = exp(-|l - l_i|^2 / (2 sigma^2)) / sum_j (...)``, no polynomial tail, no linear solve (the
weights blend the basis as Relight's resampling does), ``sigma`` the mean over training lights of
the chord distance to the nearest other training light. Relight then resamples this basis onto an
octahedral light grid for the web viewer; we evaluate it directly at the query light (which can
only help it). The prediction is decoded back to linear RGB and scored like every other method.
Bytes per pixel: ``4 k`` coefficients plus the basis and mean, ``4 * 3 n_train (k + 1) / m``.
What we are unsure of: Relight's exact kernel normalisation and width factor, and whether its
PCA is taken per channel (``yrbf``) or, as here, over RGB together (``rbf``).

Budget of the summary: "at <= 108 bytes/px" (HSH3's 9 x 3 float32) allows a basis overhead of 10 %,
i.e. bytes/px <= 118.8, because every model's count includes its basis spread over the pixels
(rank 9 RGB is 108 + basis). Nothing here is tuned to the data: the ranks, allocations and
peer settings are the ones named in the targets; the smooth model's grid (tails, widths, ridge weights)
is fixed in ``linbtf.render.angular`` before the run.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _machine
import _neural_rti

import linbtf
from linbtf.color import srgb_decode, srgb_encode
from linbtf.workflows.evaluate import BASELINES, MethodResult, evaluate, parse_holdout

# The scoring helpers are the workflow's private ones; by import_module because the package's
# attribute ``linbtf.workflows.evaluate`` is the function, not the module.
ev_mod = importlib.import_module("linbtf.workflows.evaluate")

BUDGET = 108.0
BUDGET_TOL = 1.10
PCA_K = (9, 27)
#: HSH orders of the per-component candidate (4 and 9 functions of the light per eigen-ABRDF).
HSH_COMPONENT_ORDERS = (2, 3)
PSM_OBJECTS = ("buddha", "cat", "gray", "horse", "owl", "rock")
SYNTH = (("leather", "ubo2003", 8), ("fabric", "dome1", 19))
SYNTH_SIZE = 8


# -- PCA + RBF (Relight) ----------------------------------------------------------------------------

def relight_sigma(lights: np.ndarray) -> float:
    d = np.linalg.norm(lights[:, None] - lights[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(d.min(axis=1).mean())


def pca_rbf_predict(rgb, light, train, test, k):
    """(q, m, 3) linear RGB at the test lights; rgb (3, n, m) linear."""
    enc = srgb_encode(rgb[:, train])  # (3, s, m); srgb_encode clips to [0, 1] as an 8-bit image does
    s, m = train.size, rgb.shape[2]
    X = enc.reshape(3 * s, m).T  # (m, 3s): channel-major
    mu = X.mean(axis=0)
    Xc = X - mu
    C = Xc.T @ Xc / m
    evals, evecs = np.linalg.eigh(C)
    k = min(k, 3 * s)
    B = evecs[:, ::-1][:, :k]  # (3s, k)
    coef = Xc @ B  # (m, k)
    tl = light[train]
    sigma = relight_sigma(tl)
    out = np.empty((test.size, m, 3))
    for i, row in enumerate(test):
        d2 = ((tl - light[row]) ** 2).sum(1)
        w = np.exp(-(d2 - d2.min()) / (2 * sigma ** 2))
        w /= w.sum()
        for c in range(3):
            sl = slice(c * s, (c + 1) * s)
            out[i, :, c] = w @ mu[sl] + coef @ (w @ B[sl])
    return srgb_decode(np.clip(out, 0.0, 1.0)), k


def run_pca_rbf(btf, holdout, seed=0):
    rgb = btf.to_color_model("rgb").data
    light, view = btf.sampling.light, btf.sampling.view
    results = []
    for k in PCA_K:
        res = MethodResult(name=f"pca-rbf k={k}", kind="pca-rbf")
        if not ev_mod._single_view(view):
            res.skipped = "a function of the light for one view; the data has several views"
            results.append(res)
            continue
        for test in parse_holdout(holdout, btf.n, seed=seed):
            train = np.setdiff1d(np.arange(btf.n), test)
            pred, kk = pca_rbf_predict(rgb, light, train, test, k)
            res.bytes_per_pixel = float(4 * kk + 4 * 3 * train.size * (kk + 1) / btf.m)
            ev_mod._score(res, ev_mod._held_out(rgb, test, btf), pred)
        results.append(res)
    return results


def run_hsh_components(btf, holdout, *, rank=9, color_model="rgb", orders=HSH_COMPONENT_ORDERS, seed=0):
    """The model with each eigen-ABRDF (column of U) a hemispherical-harmonics function of the light.

    The issue's third candidate representation of the model's angular side, beside the smooth RBF
    and the barycentric blend: the rank-``rank`` fit of the training rows, each column of each
    channel's U fitted by least squares with HSH of ``order`` (``linbtf.acquisition.sparse.baselines``'s
    basis and fit operator, the HSH baselines' own), evaluated at the held-out lights, decoded like the
    model. One view only (a function of the light).
    """
    from linbtf.acquisition.sparse.baselines import hsh_basis, light_fit_operator
    from linbtf.model import ChannelModel, LinearModel

    rgb = btf.to_color_model("rgb").data
    light = btf.sampling.light
    out = [
        MethodResult(name=f"model r={rank} {color_model} hsh{order}", kind="model", rank=rank, color_model=color_model)
        for order in orders
    ]
    if not ev_mod._single_view(btf.sampling.view):
        for res in out:
            res.skipped = "a function of the light for one view; the data has several views"
        return out
    for test in parse_holdout(holdout, btf.n, seed=seed):
        train = np.setdiff1d(np.arange(btf.n), test)
        held = ev_mod._held_out(rgb, test, btf)
        model = None  # one fit per fold, shared by the orders
        for order, res in zip(orders, out):
            if res.skipped:
                continue
            if train.size < order ** 2:
                res.skipped = f"needs at least {order ** 2} training lights, has {train.size}"
                continue
            if model is None:
                model = linbtf.fit(btf.subset(train), min(rank, train.size, btf.m), color_model=color_model)
            P = light_fit_operator(hsh_basis(light[train], order), f"hsh{order}")  # (t, s)
            F = hsh_basis(light[test], order)  # (q, t)
            channels = {
                c: ChannelModel(F @ (P @ cm.U.astype(np.float64)), cm.S, cm.V, norm2=cm.norm2)
                for c, cm in model.channels.items()
            }
            at_test = LinearModel(channels, btf.sampling.subset(test), btf.shape, color_model=color_model)
            pred = np.moveaxis(at_test.reconstruct().to_color_model("rgb").data, 0, -1)  # (q, m, 3)
            coefficients = sum(cm.rank for cm in model.channels.values())
            # the basis is order^2 HSH coefficients per component, spread over the pixels
            res.bytes_per_pixel = ev_mod._model_bytes(coefficients, order ** 2, btf.m)
            ev_mod._score(res, held, pred)
    return out


def run_neural_rti(btf, holdout, seed=0):
    """The NeuralRTI autoencoder (benchmarks/_neural_rti.py), trained once per held-out split."""
    res = MethodResult(name="neural-rti", kind="neural-rti")
    if not _neural_rti.available():
        res.skipped = "torch is not installed (pip install torch): neural-rti skipped"
        return res
    if not ev_mod._single_view(btf.sampling.view):
        res.skipped = "a function of the light for one view; the data has several views"
        return res
    rgb = btf.to_color_model("rgb").data
    for test in parse_holdout(holdout, btf.n, seed=seed):
        train = np.setdiff1d(np.arange(btf.n), test)
        pred, res.bytes_per_pixel = _neural_rti.neural_rti_predict(rgb, btf.sampling.light, train, test, seed=seed)
        ev_mod._score(res, ev_mod._held_out(rgb, test, btf), pred)
    return res


# -- cases -------------------------------------------------------------------------------------------

def tag(results, suffix):
    for r in results:
        if r.kind == "model":
            r.name = f"{r.name} {suffix}"
    return results


def photo_case(btf, holdout, per_channel):
    """evaluate() three times (smooth rgb + baselines; smooth ubo2014 with the allocation; interpolate)."""
    e1 = evaluate(btf, holdout=holdout, ranks=(9,), color_models=("rgb",), method="smooth", baselines=BASELINES)
    e2 = evaluate(btf, holdout=holdout, ranks=(9, per_channel), color_models=("ubo2014",), method="smooth",
                  baselines=())
    e3 = evaluate(btf, holdout=holdout, ranks=(9,), color_models=("rgb", "ubo2014"), method="interpolate",
                  baselines=())
    models = tag(e1.results[:1], "smooth") + tag(e2.results, "smooth") + tag(e3.results, "interpolate")
    return models + run_hsh_components(btf, holdout) + e1.results[1:] + run_pca_rbf(btf, holdout) + [
        run_neural_rti(btf, holdout)
    ]


def view_subset(sampling_name, every):
    s = linbtf.sampling.preset(sampling_name)
    views, inv = np.unique(np.round(s.view, 9), axis=0, return_inverse=True)
    keep = np.isin(inv.ravel(), np.arange(0, len(views), every))
    return np.flatnonzero(keep), len(views)


def synth_case(kind, sampling_name, every, holdout="random:0.2", seed=0):
    """Model fits done here (to also score training pairs); baselines by evaluate()."""
    rows, n_views = view_subset(sampling_name, every)
    full = linbtf.synth.material(kind, SYNTH_SIZE, sampling=sampling_name, rng=0)
    btf = full.subset(rows)
    rgb = btf.to_color_model("rgb").data
    test = parse_holdout(holdout, btf.n, seed=seed)[0]
    train = np.setdiff1d(np.arange(btf.n), test)
    probe = train[np.linspace(0, train.size - 1, min(train.size, test.size)).round().astype(int)]
    sub = btf.subset(train)
    results, measured = [], {}
    for cm in ("rgb", "ubo2014"):
        model = linbtf.fit(sub, 9, color_model=cm)
        nch = len(model.channels)
        for method in ("smooth", "interpolate"):
            res = MethodResult(name=f"model r=9 {cm} {method}", kind="model", rank=9, color_model=cm)
            res.bytes_per_pixel = ev_mod._model_bytes(nch * 9, train.size, btf.m)
            tr = MethodResult(name=res.name + " @measured", kind="model")
            for rows_, target in ((test, res), (probe, tr)):
                # the model's own rows index the training subset: render by direction
                pred = ev_mod._predict(model, btf.sampling, rows_, method=method)
                ev_mod._score(target, ev_mod._held_out(rgb, rows_, btf), pred)
            measured[res.name] = {"measured_rel_error": tr.mean_rel_error, "heldout_rel_error": res.mean_rel_error,
                                  "ratio": res.mean_rel_error / tr.mean_rel_error,
                                  "measured_psnr": tr.mean_psnr, "probe_rows": int(probe.size)}
            results.append(res)
    e = evaluate(btf, holdout=holdout, seed=seed, color_models=(), baselines=BASELINES)
    results += e.results + run_pca_rbf(btf, holdout, seed) + [run_neural_rti(btf, holdout, seed)]
    info = {"sampling": sampling_name, "views": f"every {every}th of {n_views}", "pairs": int(btf.n),
            "texels": int(btf.m)}
    return results, btf, info, measured


# -- report ------------------------------------------------------------------------------------------

def table(name, results):
    lines = [f"== {name}", f"{'method':<34} {'bytes/px':>9} {'PSNR dB':>8} {'SSIM':>7} {'worst dB':>9}"]
    for r in results:
        if r.skipped:
            lines.append(f"{r.name:<34} skipped: {r.skipped}")
        else:
            lines.append(f"{r.name:<34} {r.bytes_per_pixel:>9.1f} {ev_mod._f(r.mean_psnr, 8, 2)} "
                         f"{ev_mod._f(r.mean_ssim, 7, 4)} {ev_mod._f(r.worst_psnr, 9, 2)}")
    return lines


def summary(results):
    ran = [r for r in results if not r.skipped]
    within = [r for r in ran if r.bytes_per_pixel <= BUDGET * BUDGET_TOL]
    models = [r for r in within if r.kind == "model"]
    peers = [r for r in within if r.kind not in ("model", "nearest", "knn")]
    best_model = max(models, key=lambda r: r.mean_psnr, default=None)
    best_model_any = max((r for r in ran if r.kind == "model"), key=lambda r: r.mean_psnr, default=None)
    best_peer = max(peers, key=lambda r: r.mean_psnr, default=None)
    by = {r.name: r for r in ran}
    out = {"best_model_in_budget": best_model.name if best_model else None,
           "best_model_psnr": best_model.mean_psnr if best_model else None,
           "best_model_any_budget": best_model_any.name if best_model_any else None,
           "best_peer_in_budget": best_peer.name if best_peer else None}
    m = best_model if best_model else best_model_any
    if m is not None:
        if "hsh3" in by:
            out["model_minus_hsh3_db"] = m.mean_psnr - by["hsh3"].mean_psnr
        if best_peer is not None:
            out["model_minus_best_peer_db"] = m.mean_psnr - best_peer.mean_psnr
        if "nearest" in by:
            out["model_minus_nearest_db"] = m.mean_psnr - by["nearest"].mean_psnr
            out["model_worst_minus_nearest_worst_db"] = m.worst_psnr - by["nearest"].worst_psnr
        if "knn" in by:
            out["model_minus_knn_db"] = m.mean_psnr - by["knn"].mean_psnr
        out["model_used"] = m.name
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "angular.json"))
    args = ap.parse_args(argv)
    machine = _machine.describe()
    print(f"machine: {machine['machine']} {machine['processor']}, {machine['cores']} cores (os.cpu_count), "
          f"python {machine['python']}, numpy {machine['numpy']}, BLAS {machine['blas']}, "
          f"OPENBLAS_CORETYPE {machine['OPENBLAS_CORETYPE']}", flush=True)
    if not _neural_rti.available():
        print("torch is not installed: neural-rti is skipped (pip install torch)", flush=True)
    t_all = time.perf_counter()
    cases = []

    def record(name, holdout, results, extra=None):
        summ = summary(results)
        for ln in table(f"{name} ({holdout})", results):
            print(ln)
        print("summary: " + ", ".join(f"{k} {v:+.2f}" if isinstance(v, float) else f"{k} {v}"
                                      for k, v in summ.items()), flush=True)
        cases.append({"case": name, "holdout": holdout, **(extra or {}), "summary": summ,
                      "methods": [{k: v for k, v in r.to_json().items() if k != "per_direction"}
                                  | {"per_direction_psnr": [ev_mod._num(p) for p in r.psnr]} for r in results]})

    from linbtf.io.photographs import import_photographs
    from linbtf.io.psm import load_psm

    t = time.perf_counter()
    lion = import_photographs("/work/shared/data/rti-lion")
    res = photo_case(lion, "every:5", (21, 1, 1))
    record("rti-lion", "every:5", res, {"rows": lion.n, "texels": lion.m, "seconds": time.perf_counter() - t})
    for obj in PSM_OBJECTS:
        t = time.perf_counter()
        btf = load_psm("/work/shared/data/psm", obj)
        res = photo_case(btf, "loo", (11, 1, 1))
        record(f"psm-{obj}", "loo", res, {"rows": btf.n, "texels": btf.m, "seconds": time.perf_counter() - t})
    for kind, sname, every in SYNTH:
        t = time.perf_counter()
        res, btf, info, measured = synth_case(kind, sname, every)
        name = f"synth-{kind}-{sname}"
        record(name, "random:0.2", res, {**info, "measured_vs_heldout": measured,
                                         "seconds": time.perf_counter() - t})
        for k, v in measured.items():
            ok = "meets" if v["ratio"] <= 1.1 else "misses"
            print(f"  {k}: rel. error measured {v['measured_rel_error']:.4f}, held-out "
                  f"{v['heldout_rel_error']:.4f}, ratio {v['ratio']:.2f} ({ok} <= 1.1)")
    total = time.perf_counter() - t_all
    print(f"total {total:.0f} s")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"machine": machine, "seconds": total, "budget_bytes_per_pixel":
                                          BUDGET * BUDGET_TOL, "cases": cases}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
