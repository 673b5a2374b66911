"""The main job: a small synthetic database, one linear model per material, a report.

``linbtf demo --out DIR`` (what ``make demo`` runs) renders a few materials of
each of the paper's kinds, fits each material's truncated SVD in the paper's
colour space (log Y and chroma), and writes ``DIR/report.html`` with the
figures and ``DIR/results.json`` with every number shown.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from ._atomic import atomic_write
from .btf import Btf
from .linalg import psnr, row_errors
from .linalg.metrics import relative_difference
from .model import fit
from .report import Report, figures
from .sampling import preset
from .synth import PAPER_KINDS, iter_database
from .version import __version__

__all__ = ["run_demo", "REPORT_RANKS"]

#: Ranks at which errors are tabulated.
REPORT_RANKS = (1, 2, 4, 8, 16, 32, 64, 128, 256)
#: Ranks shown in the reconstruction figure.
FIGURE_RANKS = (4, 16, 64)


def _rgb_psnr(btf, model) -> float:
    """PSNR (dB) of the decoded RGB reconstruction; peak = the reference's RGB range."""
    ref = btf.data.astype(np.float64)
    rec = model.reconstruct().to_color_model("rgb").data.astype(np.float64)
    mse = float(np.mean((ref - rec) ** 2))
    return float(psnr(mse, ref.max() - ref.min()))


def _figure_pairs(sampling):
    """Three angle pairs that show different effects: frontal, oblique light, grazing."""
    wanted = [
        ([0.3, 0.2, 0.93], [0, 0, 1]),
        ([0.85, 0.0, 0.52], [0.0, 0.0, 1.0]),
        ([-0.6, 0.5, 0.62], [0.5, -0.3, 0.81]),
    ]
    rows = []
    for light, view in wanted:
        light = np.asarray(light) / np.linalg.norm(light)
        view = np.asarray(view) / np.linalg.norm(view)
        rows.append(sampling.nearest(light, view))
    return rows


def _channel_numbers(btf, model) -> dict:
    out = {}
    data = btf.to_color_model(model.color_model)
    for ch, cm in model.channels.items():
        # One pass over the data gives both the per-texture errors and the direct total error.
        res, nrm = row_errors(data.matrix(ch), cm.U, cm.S, cm.V)
        tex = {ch: np.sqrt(res / nrm)}
        direct = {ch: float(np.sqrt(res.sum() / nrm.sum()))}
        curve = cm.error_curve()
        worst = int(np.nanargmax(tex[ch]))
        s = btf.sampling
        out[ch] = {
            "relative_error_at_rank": {str(k): float(curve[k]) for k in REPORT_RANKS if k < curve.size},
            "relative_error_fitted_rank": {"from_spectrum": float(curve[cm.rank]), "against_data": float(direct[ch])},
            "rank_for_error": {str(t): cm.rank_for_error(t) for t in (0.05, 0.02, 0.01)},
            "texture_error": {
                "median": float(np.nanmedian(tex[ch])),
                "p95": float(np.nanpercentile(tex[ch], 95)),
                "worst": float(tex[ch][worst]),
                "worst_pair": {
                    "row": worst,
                    "light_theta_deg": float(np.rad2deg(s.light_theta[worst])),
                    "view_theta_deg": float(np.rad2deg(s.view_theta[worst])),
                },
            },
            "singular_values_head": [float(v) for v in cm.spectrum[:16]],
        }
    return out


def _common_basis_section(report, figdir, materials, models, samp, reference_rank: int = 32) -> dict:
    """Class and global log Y bases from all but the last material of each kind (a small Figure 3).

    The held-out materials are projected onto both, compared with their own
    rank-``reference_rank`` SVD, re-factorised from their coefficients, and
    classified by the nearest class subspace.
    """
    from .basis import Basis, merge, projection_errors
    from .experiments.bases import basis_summary
    from .similarity import classify

    by_kind: dict[str, list] = {}
    for b in materials:
        by_kind.setdefault(b.meta["kind"], []).append(b)
    if min(len(v) for v in by_kind.values()) < 2:
        return {}
    tests = {k: v[-1] for k, v in by_kind.items()}
    factors = {b.name: models[b.name]["logY"].U * models[b.name]["logY"].S for b in materials}
    kmax = min(samp.n, sum(f.shape[1] for n_, f in factors.items() if n_ not in {t.name for t in tests.values()}))
    class_bases, out = (
        {},
        {"reference_rank": reference_rank, "rounds": 1, "kinds": {}, "n": samp.n, "sampling": samp.name},
    )
    for kind, mats in by_kind.items():
        parts = [factors[b.name] for b in mats[:-1]]
        U, S = merge(parts, min(kmax, sum(p.shape[1] for p in parts)))
        class_bases[kind] = Basis(
            U, S, samp, channel="logY", color_model="ubo2014", materials=[b.name for b in mats[:-1]]
        )
    Ug, _ = merge([factors[b.name] for mats in by_kind.values() for b in mats[:-1]], kmax)
    for kind, test in tests.items():
        B = test.to_color_model("ubo2014").matrix("logY")
        ref = float(models[test.name]["logY"].error_curve()[reference_rank])
        entry = {"reference_error": ref, "test_materials": [test.name]}
        for which, U in (("class", class_bases[kind].U), ("global", Ug)):
            curve = projection_errors(U, B)
            entry[which] = basis_summary(curve, ref, samp.n, (16, 64, 256))
            entry[which + "_curve"] = curve
        got, errs = classify(B, class_bases)
        entry["classified_as"] = got
        # the test material's own SVD, re-factorised from its global-basis coefficients alone
        gb = Basis(Ug, np.ones(Ug.shape[1]), samp, channel="logY", color_model="ubo2014")
        own = gb.refactor(gb.project(B), reference_rank)
        entry["refactored_rank_error"] = float(own.relative_error(B))
        out["kinds"][kind] = entry
    figures.save(figures.basis_errors(out), figdir / "common_basis.png")
    for e in out["kinds"].values():
        e.pop("class_curve"), e.pop("global_curve")
    report.section(
        "A common basis (cf. the paper's Figure 3)",
        text="Class bases (per kind) and a global basis trained on the log Y fits of all but the last "
        "material of each kind; the held-out materials projected onto them, against their own "
        f"rank-{reference_rank} SVD. linbtf experiment bases runs the paper's full protocol.",
    )
    report.figure(
        "figures/common_basis.png", caption="Relative projection error of held-out materials against basis size."
    )
    report.table(
        [
            "held-out",
            f"own rank-{reference_rank} error",
            "class size to match",
            "global size to match",
            "classified as",
            f"rank-{reference_rank} re-factorised from global coefficients",
        ],
        [
            [
                e["test_materials"][0],
                e["reference_error"],
                e["class"]["size_matching_reference"] or "-",
                e["global"]["size_matching_reference"] or "-",
                e["classified_as"],
                e["refactored_rank_error"],
            ]
            for e in out["kinds"].values()
        ],
    )
    return out


def _multiplex_section(
    report, figdir, materials, samp, views: int = 8, k: int = 48, scale: float = 1 / 16, seed: int = 0
) -> dict:
    """Multiplexed acquisition of the last leather over its first ``views`` views (the paper's Figure 6).

    A linear-Y basis from the other materials (same views); single-light and
    S-matrix captures, each under-exposed by ``scale``; demultiplexed, then
    denoised by projection and by shrinkage (:mod:`linbtf.acquisition.multiplex`).
    """
    from .acquisition import multiplex as mx
    from .experiments.multiplex import curves
    from .linalg import truncated_svd
    from .report.multiplex import figure6

    if samp.grid is None or len(materials) < 2:
        return {}
    lights = samp.grid[0]
    views = min(views, samp.grid[1])
    rows = np.arange(lights * views)  # row = light + lights * view: the first views, whole
    test = next((b for b in reversed(materials) if b.meta["kind"] == "leather"), materials[-1])
    Y = {b.name: np.ascontiguousarray(b.subset(rows).to_color_model("yuv").matrix("Y")) for b in materials}
    others = np.hstack([y for name, y in Y.items() if name != test.name])
    k = min(k, *others.shape)
    U, S, _ = truncated_svd(others, k, rng=seed)
    keep = int(samp.nearest(np.array([0.6, 0.0, 0.8]), np.array([0.0, 0.0, 1.0])))
    keep = keep if keep < rows.size else lights // 3
    c = curves(Y[test.name], lights, U, S, mx.Camera(), (scale,), rng=seed, keep=keep)
    panel = {"material": test.name, "row": keep, "shape": test.shape, "scale": scale, "images": c.pop("textures")}
    figures.save(figure6(panel, f"{test.name}: angle pair {keep}, exposure x {scale:.3g}"), figdir / "multiplex.png")
    out = {
        "material": test.name,
        "lights": lights,
        "views": views,
        "blocks": mx.block_orders(lights),
        "k": k,
        "scale": scale,
        "time_seconds": {a: t[0] for a, t in c["time"].items()},
        "relative_error": {m: e[0] for m, e in c["error"].items()},
    }
    report.section(
        "Multiplexed acquisition (cf. the paper's Figure 6)",
        text=f"{test.name}, linear Y, its first {views} views: {lights} lights captured one at a time or "
        f"with S-matrix patterns (blocks {out['blocks']}), every capture auto-exposed and then "
        f"under-exposed x {scale:.3g}; demultiplexed, then denoised with a {k}-vector basis of the "
        "other materials. linbtf experiment multiplex runs the full study.",
    )
    report.figure(
        "figures/multiplex.png", caption="Demultiplexed, ground truth, denoised by projection and by shrinkage."
    )
    report.table(
        ["acquisition", "exposure time (s)", "raw error", "projected", "shrunk"],
        [
            [
                "single lights",
                out["time_seconds"]["single"],
                out["relative_error"]["single"],
                out["relative_error"]["single+project"],
                "-",
            ],
            [
                "multiplexed",
                out["time_seconds"]["multiplexed"],
                out["relative_error"]["multiplexed"],
                out["relative_error"]["multiplexed+project"],
                out["relative_error"]["multiplexed+shrink"],
            ],
        ],
    )
    return out


def _sparse_section(
    report, figdir, materials, models, samp, fraction: float = 0.06, k: int = 64, candidates: int = 32, seed: int = 0
) -> dict:
    """Sparse acquisition of the last leather from ``fraction`` of its images (the paper's section 4.1).

    A log Y class basis and an apparent BTF from the other leathers; the
    images chosen greedily on kappa(M U); every reconstruction method of
    :func:`linbtf.experiments.sparse.evaluate` against the full data.
    """
    from .acquisition import sparse as sp
    from .basis import Basis, merge
    from .experiments.sparse import evaluate
    from .report.sparse import figure_pairs, texture_figure

    test = next((b for b in reversed(materials) if b.meta["kind"] == "leather"), materials[-1])
    others = [b for b in materials if b.meta["kind"] == test.meta["kind"] and b is not test]
    if not others or min(test.shape) < 3:
        return {}
    parts = [models[b.name]["logY"].U * models[b.name]["logY"].S for b in others]
    k = min(k, sum(p.shape[1] for p in parts))
    U, S = merge(parts, k, rng=seed)
    basis = Basis(U, S, samp, channel="logY", color_model="ubo2014", materials=[b.name for b in others])
    B = np.ascontiguousarray(test.to_color_model("ubo2014").matrix("logY"))
    s = max(1, int(round(fraction * samp.n)))
    rows = sp.select(basis, s, method="greedy", rng=seed, candidates=candidates)
    patch = sp.train_patches(
        basis, [(b.to_color_model("ubo2014").matrix("logY"), b.shape) for b in others], clusters=4, q=32, rng=seed
    )
    errs, recs = evaluate(basis, B, rows, patch_model=patch, shape=test.shape)
    rng = np.random.default_rng(seed)
    out = {
        "material": test.name,
        "training": basis.materials,
        "k": k,
        "budget": s,
        "fraction": s / samp.n,
        "kappa_greedy": sp.condition_number(U[rows].astype(np.float64)),
        "kappa_random": sp.condition_number(U[rng.choice(samp.n, s, replace=False)].astype(np.float64)),
        "noise_gain": sp.noise_gain(U[rows].astype(np.float64)),
        "projection_error": float(basis.projection_error(B, [k])[0]),
        "methods": errs,
    }
    pairs = figure_pairs(samp, rows)
    figures.save(
        texture_figure(
            {test.name: (B, recs)},
            {test.name: test.shape},
            {test.name: pairs},
            {test.name: samp},
            f"{test.name}: log Y of unmeasured pairs, {s} of {samp.n} images measured",
        ),
        figdir / "sparse.png",
    )
    report.section(
        "Sparse acquisition (cf. the paper's section 4.1)",
        text=f"{test.name}: {s} of its {samp.n} images ({s / samp.n:.1%}) measured, chosen greedily on the "
        f"condition number of M U for a {k}-vector log Y basis of the other {test.meta['kind']}s "
        f"(kappa {out['kappa_greedy']:.3g}, against {out['kappa_random']:.3g} for a random choice); "
        "the rest filled in by the plain solve of eq. (1), Tikhonov (GCV), MAP (prior from the basis' "
        "singular values), an apparent BTF of 3 x 3 patch clusters, and the nearest measured image. "
        "linbtf experiment sparse runs the full study.",
    )
    report.figure("figures/sparse.png", caption="Reference and reconstructed log Y textures of unmeasured angle pairs.")
    report.table(
        ["method", "relative error (log Y)", "PSNR (dB)"],
        [
            [
                m,
                e["relative_error"] if e["relative_error"] is not None else "-",
                e["psnr_db"] if e["psnr_db"] is not None else "-",
            ]
            for m, e in errs.items()
        ]
        + [["basis floor (projection)", out["projection_error"], "-"]],
    )
    return out


def _files_section(report, out: Path, materials, models, crop: int = 16, data=None) -> dict:
    """The first model written as a UBO2014 DFMF file (half and single) and read back lazily; psm, if present.

    The decoded crop is compared with the model's own reconstruction: the
    difference is what the file's precision costs. With the psm photographs
    beside the checkout, the relative error of rank-k fits of one real object
    (photometric stereo: a Lambertian surface without shadows has rank 3).
    """
    from . import io

    btf = materials[0]
    model = models[btf.name]
    h, w = btf.shape
    c = min(crop, h, w)
    cols = (np.arange(c)[:, None] * w + np.arange(c)[None, :]).reshape(-1)
    rows = []
    result = {"material": btf.name, "crop": c, "files": {}}
    ref = np.stack([(cm.U * cm.S) @ cm.V[cols].T for cm in model.channels.values()])
    for dtype in ("half", "single"):
        # The half-precision file stays in the output (for other tools); the others only for their size.
        path = io.write(out / "models" / f"{btf.name}-{dtype}.btf", model, dtype=dtype)
        got = io.open_btf(path).crop(0, 0, c, c).data
        err = relative_difference(ref, got)
        result["files"][dtype] = {"bytes": path.stat().st_size, "relative_difference": err}
        rows.append([f"DFMF {dtype}", path.stat().st_size / 2**20, err])
        if dtype != "half":
            path.unlink()
    npz = io.write(out / "models" / f"{btf.name}.npz", model)
    rows.append(["linbtf .npz (float32 U, S, V)", npz.stat().st_size / 2**20, 0.0])
    result["files"]["npz"] = {"bytes": npz.stat().st_size}
    npz.unlink()
    report.section(
        "Files: the model as a UBO2014 .btf",
        text=f"The rank-{model.ranks['logY']} model of {btf.name} written as DFMF (the Bonn format, "
        "readable by btflib and btf-extractor) and read back lazily: the header, then a "
        f"{c} x {c} crop decoded from the factors alone. The difference to the model's own "
        "reconstruction is the stored precision's cost (linbtf info FILE shows the header).",
    )
    report.table(["file", "MiB", "relative difference of the decoded crop"], rows)
    psm = io.psm.default_folder(root=data)
    if psm is not None:
        cat = io.load_psm(psm, "cat")
        ranked = fit(cat, 6, color_model="rgb", method="exact")
        errs = {ch: [float(e) for e in ranked[ch].error_curve()[1:7]] for ch in ranked.channel_names}
        result["psm"] = {
            "object": "cat",
            "pixels": cat.m,
            "saturated": cat.meta["saturated_count"],
            "relative_error_rank_1_to_6": errs,
        }
        report.paragraph(
            f"Real photographs (shared/data/psm, linbtf.io.load_psm): the cat, {cat.m:,} masked pixels "
            f"under 12 lights, sRGB-linearised, {cat.meta['saturated_count']} saturated values flagged. "
            "Relative error of the exact rank-k fit of the green channel, k = 1..6: "
            + ", ".join(f"{e:.3g}" for e in errs["G"])
            + " (a Lambertian surface without shadows would be exactly rank 3)."
        )
    return result


def _photographs_section(report, figdir: Path, out: Path, data=None) -> dict | None:
    """import -> fit -> export -> compare on the psm cat (the README's "your own photographs" chain)."""
    from . import io

    psm = io.psm.default_folder(root=data)
    if psm is None:
        return None
    from .workflows.chain import chain_figure, photograph_chain

    res = photograph_chain(psm, out / "photographs", ranks=(3, 6), object="cat")
    figures.save(chain_figure(res, title="psm cat: measured, rank-k models, error maps"), figdir / "photographs.png")
    rows = [
        [f"rank {k}", c.relative_error["R"], c.relative_error["G"], c.relative_error["B"], c.psnr["G"], c.rmse_log_y]
        for k, c in sorted(res["comparisons"].items())
    ]
    btf = res["btf"]
    interp = res["exports"]["interpolated"]
    report.section(
        "Your own photographs: import, fit, export, compare",
        text=f"The psm cat imported as a user's folder would be (linbtf import: {btf.m:,} masked pixels, "
        f"{btf.n} lights, {btf.meta['encoding']}, {btf.meta['saturated_count']} saturated values), "
        "fitted in the default colour model (log Y and chroma), exported at a measured light and "
        "compared with the photographs in linear RGB (linbtf compare).",
    )
    report.figure(
        "figures/photographs.png",
        caption="Measured texture, rank-k reconstructions and their per-texel "
        "error maps, masked pixels back in the image.",
    )
    report.table(["model", "rel. error R", "G", "B", "PSNR G (dB)", "RMSE log Y"], rows)
    report.paragraph(
        f"At an unmeasured light the model is {interp['method']} between measured rows "
        + ", ".join(f"{r} ({w:.2f})" for r, w in zip(interp["rows"], interp["weights"]))
        + f" (photographs/interpolated.png, exposure {interp['exposure']:.3g})."
    )
    return {
        "object": "cat",
        "pixels": btf.m,
        "comparisons": {k: c.to_dict(arrays=False) for k, c in res["comparisons"].items()},
    }


def _viewer_section(report, out: Path, btf, model, rank: int = 64) -> dict:
    """The first material in the browser viewer (``linbtf view``), written beside the report and linked."""
    import html

    from .view import write_viewer

    index, packed = write_viewer(model, out / "viewer", rank=min(rank, min(model.ranks.values())), reference=btf)
    report.section(
        "In the browser",
        text=f"{btf.name} relit live in WebGL2 under any light and view (the same "
        "interpolation and colour decoding as linbtf.render), on a flat patch, a sphere or a cylinder, "
        "and side by side with the measured images. The folder works opened from disk.",
    )
    link = f"viewer/index.html  ({btf.name}, rank {packed.meta['rank']})"
    report.parts.append(f'<p><a href="viewer/index.html">{html.escape(link)}</a></p>')
    return {
        "index": str(index.relative_to(out)),
        "rank": packed.meta["rank"],
        "bytes_per_texel": packed.bytes_per_texel(),
    }


def _mitsuba_section(report, figdir, btf, model, rank: int = 32) -> dict:
    """The viewer's material rendered by the Mitsuba 3 plugin on a sphere and a cloth."""
    from .render.mitsuba import RenderError
    from .render.scenes import render_figures

    report.section(
        "Rendered in Mitsuba 3",
        text=f"{btf.name} (the material of the viewer page above), its "
        f"rank-{rank} model evaluated by the linbtf BSDF (linbtf.render.mitsuba: the viewer's "
        "interpolation and colour decoding) on a sphere and a hanging cloth; "
        "linbtf render MODEL -o IMAGE renders any model.",
    )
    try:
        from .render.mitsuba import llvm_library

        # With LLVM 19 the kernel renders at 16 spp and about 4 px a texel (scale 2: 256 px for a 32-texel
        # material, at most 256) in seconds, so the texture is recognisable; scalar_rgb keeps the small default.
        px = int(min(256, max(96, 4 * 2 * max(model.shape))))
        k = min(rank, min(model.ranks.values()))
        if llvm_library():
            info = render_figures(model, figdir, rank=k, resolution=px, spp=16, scale=2.0)
        else:
            info = render_figures(model, figdir, rank=k)
    except RenderError as exc:  # Mitsuba is an optional extra
        report.paragraph(f"Not rendered: {exc}.", css="note")
        return {"skipped": str(exc)}
    for name in info["files"]:
        report.figure(
            f"figures/render_{name}.png",
            caption=f"{btf.name} on the {name}, {info['resolution']} px, "
            f"{info['spp']} spp, {info['variant']}, {info['seconds'][name]:.1f} s.",
        )
    info["material"] = btf.name
    info["files"] = {k: f"figures/render_{k}.png" for k in info["files"]}
    return info


#: The sections of the report after the fits, in order: the steps of the demo's "report" bar.
REPORT_SECTIONS = (
    "materials",
    "eigen-ABRDFs",
    "spectra",
    "reconstructions",
    "common basis",
    "multiplexing",
    "sparse sampling",
    "files",
    "photographs",
    "viewer",
    "mitsuba",
)


def _stepper(bar):
    """``step(name)``: the previous step done, ``name`` (one of :data:`REPORT_SECTIONS`) shown as running."""
    started = []

    def step(name):
        if started:
            bar.update()
        started.append(name)
        if name is not None:
            bar.set_postfix_str(name)

    return step


def run_demo(
    out: str | os.PathLike = "demo-out",
    *,
    kinds=PAPER_KINDS,
    per_kind: int = 3,
    size: int = 32,
    sampling: str = "dome1",
    rank: int = 128,
    rng=None,
    data: str | os.PathLike | None = None,
    progress: bool = True,
    **deprecated,
) -> dict:
    """Run the main job and write ``report.html`` and ``results.json`` into ``out``.

    Parameters
    ----------
    out : path-like
        Output folder (created).
    kinds : sequence of str
        Material kinds (default the paper's wood, leather and fabric).
    per_kind : int
        Materials per kind.
    size : int
        Texels per side.
    sampling : str
        Sampling preset.
    rank : int
        Rank of the stored models (capped by the data); errors of all other
        ranks come from the full spectrum.
    rng : numpy.random.Generator or int, optional
        Random state (:func:`linbtf.rng.as_generator`; default 0): an integer is the
        database's seed as it is, a Generator gives one (:func:`linbtf.rng.seed_of`).
        Formerly ``seed=`` (still accepted, with a DeprecationWarning).
    data : path-like, optional
        The folder of the real data sets (``psm``, for the photographs'
        sections); default ``$LINBTF_DATA`` (:func:`linbtf.io.psm.data_root`).
        Without either those sections are left out.

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    from tqdm.auto import tqdm

    from .deprecation import renamed_keyword
    from .rng import seed_of

    rng = renamed_keyword(deprecated, "seed", "rng", rng, "run_demo")
    rng = 0 if rng is None else rng
    seed = int(rng) if isinstance(rng, (int, np.integer)) else seed_of(rng)
    t_start = time.perf_counter()
    out = Path(out)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    samp = preset(sampling)
    rank = min(rank, samp.n, size * size)

    materials, models, results = [], {}, []
    db = iter_database(kinds=kinds, per_kind=per_kind, size=size, sampling=samp, rng=seed)
    total = len(kinds) * per_kind
    for _ in tqdm(range(total), desc="render + fit", unit="material", disable=not progress):
        t0 = time.perf_counter()
        btf = next(db)
        t_render = time.perf_counter() - t0
        t0 = time.perf_counter()
        model = fit(btf, rank, method="exact")  # exact: the whole spectrum, every rank's error
        t_fit = time.perf_counter() - t0
        materials.append(btf)
        models[btf.name] = model
        results.append(
            {
                "name": btf.name,
                "kind": btf.meta["kind"],
                "params": btf.meta["params"],
                "render_seconds": t_render,
                "fit_seconds": t_fit,
                "rank": rank,
                "rgb_psnr_db_at_rank": _rgb_psnr(btf, model),
                "channels": _channel_numbers(btf, model),
            }
        )

    # What follows the fits (figures, the common basis, multiplexing, sparse sampling, the files, the
    # viewer, the Mitsuba render) takes minutes too: one bar over its sections, naming the one running.
    steps = tqdm(total=len(REPORT_SECTIONS), desc="report", unit="section", disable=not progress)
    step = _stepper(steps)
    report = Report("linbtf demo: linear models of synthetic material BTFs")
    report.paragraph(
        f"{total} synthetic materials ({', '.join(kinds)}; {per_kind} each), {size} x {size} texels on the "
        f"{samp.name} sampling ({samp.n} angle pairs). Each material is fitted per channel in the paper's "
        f"colour space (log Y, U/Y, V/Y) by an exact truncated SVD of rank {rank}; errors of every other rank "
        "follow from the full singular value spectrum (Eckart-Young)."
    )

    step("materials")
    report.section(
        "Materials",
        text="Each material rendered on a sphere (nearest-neighbour BTF lookup, "
        "light from the upper right) beside one texture.",
    )
    figures.save(figures.material_views(materials), figdir / "materials.png")
    report.figure("figures/materials.png", caption="Rendered views of each material.")

    step("eigen-ABRDFs")
    report.section("Eigen-ABRDFs (cf. the paper's Figure 1)")
    first_of_kind: dict[str, Btf] = {}
    for btf in materials:
        first_of_kind.setdefault(btf.meta["kind"], btf)
    for kind, btf in first_of_kind.items():
        fname = f"eigen_abrdfs_{kind}.png"
        figures.save(
            figures.eigen_abrdfs(models[btf.name]["logY"], samp, count=8, title=f"log(Y) eigen-ABRDFs of {btf.name}"),
            figdir / fname,
        )
        report.figure(
            f"figures/{fname}", caption=f"Leading log(Y) basis vectors of {btf.name} (rows: views, columns: lights)."
        )

    step("spectra")
    report.section("Spectra and error against rank")
    for ch in models[materials[0].name].channel_names:
        fname = f"spectrum_{ch.replace('/', '_')}.png"
        figures.save(figures.spectra({n: m[ch] for n, m in models.items()}, title=f"channel {ch}"), figdir / fname)
        report.figure(f"figures/{fname}", caption=f"Channel {ch}: normalised singular values and relative error.")
    rows = []
    for r in results:
        ch = r["channels"]["logY"]
        rows.append(
            [r["name"]]
            + [ch["relative_error_at_rank"].get(str(k), float("nan")) for k in (4, 16, 64, 128)]
            + [ch["rank_for_error"]["0.02"], ch["rank_for_error"]["0.01"], r["rgb_psnr_db_at_rank"]]
        )
    report.table(
        [
            "material",
            "logY err k=4",
            "k=16",
            "k=64",
            "k=128",
            "rank for 2 %",
            "rank for 1 %",
            f"RGB PSNR dB (k={rank})",
        ],
        rows,
    )

    step("reconstructions")
    report.section("Reference and reconstructed textures (cf. the paper's Figure 4)")
    pairs = _figure_pairs(samp)
    for kind, btf in first_of_kind.items():
        fname = f"reconstruction_{kind}.png"
        figures.save(
            figures.reconstructions(
                btf, models[btf.name], FIGURE_RANKS, pairs, title=f"{btf.name}: reference and rank-k reconstructions"
            ),
            figdir / fname,
        )
        report.figure(f"figures/{fname}", caption=f"{btf.name}: RGB decoded from the per-channel models.")

    step("common basis")
    common = _common_basis_section(report, figdir, materials, models, samp)
    step("multiplexing")
    multiplexed = _multiplex_section(report, figdir, materials, samp, seed=seed)
    step("sparse sampling")
    sparse = _sparse_section(report, figdir, materials, models, samp, seed=seed)
    step("files")
    files = _files_section(report, out, materials, models, data=data)
    step("photographs")
    photographs = _photographs_section(report, figdir, out, data=data)
    step("viewer")
    viewer = _viewer_section(report, out, materials[0], models[materials[0].name])
    step("mitsuba")
    rendered = _mitsuba_section(report, figdir, materials[0], models[materials[0].name])

    step(None)
    steps.close()
    wall = time.perf_counter() - t_start
    summary = {
        "linbtf_version": __version__,
        "machine": platform.platform(),
        "python": platform.python_version(),
        "sampling": samp.name,
        "n": samp.n,
        "size": size,
        "m": size * size,
        "kinds": list(kinds),
        "per_kind": per_kind,
        "seed": seed,
        "rank": rank,
        "wall_seconds": wall,
        "render_seconds_mean": float(np.mean([r["render_seconds"] for r in results])),
        "fit_seconds_mean": float(np.mean([r["fit_seconds"] for r in results])),
        "materials": results,
        "common_basis": common,
        "multiplex": multiplexed,
        "sparse": sparse,
        "files": files,
        "photographs": photographs,
        "viewer": viewer,
        "mitsuba": rendered,
    }
    report.section("Run").paragraph(
        f"Wall time {wall:.1f} s; mean render time {summary['render_seconds_mean']:.2f} s and mean fit time "
        f"{summary['fit_seconds_mean']:.2f} s per material; linbtf {__version__}, {platform.platform()}.",
        css="note",
    )
    with atomic_write(out / "results.json", "w") as fh:
        json.dump(summary, fh, indent=1)
    report.write(out / "report.html")
    return summary
