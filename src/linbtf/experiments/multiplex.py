"""Multiplexed acquisition: noise gain, acquisition time at equal error, real photographs.

den Brok et al. 2015, section 4.2 (docs/architecture.md section 2.6). Three parts:

1. **Noise gain against theory.** Flat images under n single lights and under
   the n patterns of an S-matrix, same exposure per capture; the measured
   ratio of noise standard deviations (single over demultiplexed) against
   :func:`~linbtf.acquisition.multiplex.predicted_gain`: (n + 1)/(2 sqrt(n))
   with signal-independent noise (read noise and quantisation only), and the
   photon-noise regime of Ratner and Schechner (2007), swept over
   chi = single-light photon variance / signal-independent variance.
2. **Acquisition time at equal error** on the synthetic database
   (:mod:`linbtf.synth`; linear luminance Y, a monochrome camera). For every
   test material a global basis is trained on the linear-Y fits of all
   *other* materials. Each view's 198 LEDs are captured one at a time
   (traditional) or with :func:`~linbtf.acquisition.multiplex.pattern_matrix`
   (191 + 7 S-matrix blocks), each capture auto-exposed so that nothing
   saturates, then under-exposed by a factor ``scale`` (the time knob).
   The reference is the traditional acquisition at full exposure, stored in
   the basis (``U U^T B_single``: the basis is where the BTF ends up, and its
   own misfit is common to every pipeline). A method reaches "equal error"
   at the shortest time whose relative error is within ``tolerance`` of the
   reference (log-log interpolation between the scales); a material
   **fails** for a method that never gets there at full exposure.
3. **Real photographs** (``shared/data/psm``, :func:`linbtf.io.load_psm`):
   11 of the 12 lights (an order-11 S-matrix; the 12th light left out),
   linear Y, simulated capture noise on top, a basis from the other objects.
   Pixels clipped (8-bit 255) in any used image are left out of the ground
   truth.

Errors are relative Frobenius errors against the noise-free data. Times are
sums of exposure times (no readout or LED switching overheads). Defaults fit
in about 15 minutes on two shared CPU cores: 12 materials of 24 x 24 texels
on Dome II with 3 of its 12 sample turns (198 LEDs x 11 cameras x 3 turns =
6,534 angle pairs; multiplexing acts per view on the 198 LEDs, so turns only
scale the work).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from ..acquisition import multiplex as mx
from ..deprecation import renamed_keyword
from ..errors import ShapeError
from ..linalg.metrics import relative_difference
from ..rng import as_generator, seed_of

__all__ = [
    "run",
    "measured_gain",
    "acquisition_time",
    "real_photographs",
    "denoising_table",
    "curves",
    "time_to_error",
    "summarise",
    "PAPER",
    "METHODS",
]

#: What the paper reports (section 4.2) and what theory predicts, for the side-by-side.
PAPER = {
    "time_saving": "75 % to 95 % less acquisition time than single-light illumination for most materials",
    "failures": "some leathers and fabrics with very large demultiplexing noise that projection cannot remove",
    "gain_theory": "(n + 1) / (2 sqrt(n)) for signal-independent noise (Harwit and Sloane 1979); below 1 with "
    "dominant photon noise (Ratner and Schechner 2007)",
}
#: Time factors studied: exposure factors up to 1, averaged full-exposure frames beyond (multiplexed only).
SCALES = (1 / 64, 1 / 16, 1 / 4, 1.0, 4.0, 16.0)
#: (acquisition, denoising) pairs compared; None = raw.
METHODS = {
    "single": ("single", None),
    "single+project": ("single", "project"),
    "multiplexed": ("multiplexed", None),
    "multiplexed+project": ("multiplexed", "project"),
    "multiplexed+shrink": ("multiplexed", "shrink"),
    "multiplexed+wiener": ("multiplexed", "wiener"),
    "multiplexed+auto": ("multiplexed", "auto"),
}


def _seed(rng, deprecated: dict, where: str) -> int:
    """The integer seed of ``rng`` (or of the former ``seed=``, with a DeprecationWarning)."""
    old = renamed_keyword(deprecated, "seed", "rng", None, where)
    return seed_of(rng if old is None else old)


def _relative_error(A: np.ndarray, B: np.ndarray) -> float:
    """Estimate A against the noise-free B: :func:`linbtf.linalg.metrics.relative_difference`."""
    return relative_difference(B, A)


# -- 1. noise gain ------------------------------------------------------------------------------
def measured_gain(
    *,
    orders=(7, 15, 63, 255),
    pixels: int = 20000,
    chis=tuple(np.logspace(-2, 2, 9)),  # noqa: B008 - an immutable tuple, made once
    photons: float = 100.0,
    read_noise: float = 20.0,
    rng=0,
    **deprecated,
) -> dict:
    """Measured against predicted S-matrix gain, without and with photon noise.

    Parameters
    ----------
    orders : sequence of int
        S-matrix orders.
    pixels : int
        Pixels per flat image (the sample of the noise statistics).
    chis : sequence of float
        Photon-to-signal-independent variance ratios of the photon sweep.
    photons : float
        Single-light electrons in the signal-independent part (shot noise
        off there).
    read_noise : float
        Read noise, electrons rms.
    rng : numpy.random.Generator or int
        Random state (:func:`linbtf.rng.as_generator`; formerly ``seed=``).

    Returns
    -------
    dict
        ``signal_independent``: per order, measured and predicted gain;
        ``photon``: per order, chi, measured and predicted gain arrays and the
        predicted break-even chi = (n - 1)/(n + 1).
    """
    gen = as_generator(_seed(rng, deprecated, "measured_gain"))

    def measure(cam, n, electrons):
        L = np.full((n, pixels), electrons / cam.flux, np.float32)  # unit exposure
        S = mx.s_matrix(n)
        single = mx.acquire(cam, L, exposure=1.0, rng=gen)
        mux = mx.acquire(cam, L, M=S, exposure=1.0, rng=gen)
        if single.saturated.any() or mux.saturated.any():
            raise ShapeError("the gain measurement saturated: lower photons or raise the full well")
        return float(np.std(single.values - L) / np.std(mx.demultiplex(S, mux) - L))

    flat = mx.Camera(read_noise=read_noise, shot_noise=False)
    # A deep well (and a 24-bit ADC) so that bright patterns never clip in the photon sweep.
    deep = mx.Camera(read_noise=read_noise, full_well=1e8, bits=24)
    out = {"pixels": pixels, "read_noise": read_noise, "signal_independent": {}, "photon": {}}
    for n in orders:
        out["signal_independent"][str(n)] = {
            "measured": measure(flat, n, photons),
            "predicted": mx.predicted_gain(n, photon_to_read=0.0),
        }
        chi = np.asarray(chis, dtype=np.float64)
        measured = [measure(deep, n, c * deep.floor_variance) for c in chi]
        out["photon"][str(n)] = {
            "chi": chi.tolist(),
            "measured": measured,
            "predicted": mx.predicted_gain(n, photon_to_read=chi).tolist(),
            "break_even_chi": (n - 1) / (n + 1),
        }
    return out


# -- 2. acquisition time at equal error ------------------------------------------------------------
def curves(
    B: np.ndarray,
    lights: int,
    basis_U: np.ndarray,
    basis_S: np.ndarray,
    camera,
    scales,
    *,
    M=None,
    rng=0,
    keep: int | None = None,
) -> dict:
    """Error against acquisition time of every :data:`METHODS` entry for one material.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        Noise-free linear data, rows ``light + lights * view``.
    lights : int
        Lights per view (the multiplexed dimension).
    basis_U, basis_S : ndarray, shapes (n, k), (k,)
        Denoising basis and its singular values.
    camera : Camera
    scales : sequence of float
        Time factors: up to 1 a factor on the auto exposure (1 = the well
        filled), above 1 whole numbers of averaged full-exposure frames
        (multiplexed captures only).
    M : ndarray, shape (lights, lights), optional
        Patterns (default :func:`~linbtf.acquisition.multiplex.pattern_matrix`).
    rng : numpy.random.Generator, int or numpy.random.SeedSequence
        Random state of the capture noise (:func:`linbtf.rng.as_generator`).
    keep : int, optional
        Row of B whose textures are kept (for figures) at the smallest scale.

    Returns
    -------
    dict
        ``scales``, ``time`` ({"single": [...], "multiplexed": [...]}, seconds)
        and ``error`` ({method: [...]}) per scale of each acquisition;
        ``textures`` when ``keep``.
    """
    gen = as_generator(rng)
    n, m = B.shape
    if n % lights:
        raise ShapeError(f"{n} rows are not a whole number of views of {lights} lights")
    M = mx.pattern_matrix(lights) if M is None else M
    Bv = B.reshape(n // lights, lights, m)
    res = {
        "scales": {"single": [float(s) for s in scales if s <= 1], "multiplexed": list(map(float, scales))},
        "time": {"single": [], "multiplexed": []},
        "error": {k: [] for k in METHODS},
    }
    textures = {}
    for i, scale in enumerate(scales):
        for acq, patterns in (("single", None), ("multiplexed", M)):
            if acq == "single" and scale > 1:
                continue  # the reference is one full exposure: longer single-light captures never help it
            est, var, _, _, t = mx.capture_views(camera, Bv, M=patterns, scale=scale, rng=gen)
            est, var = est.reshape(n, m), var.reshape(n, m)
            res["time"][acq].append(t)
            for name, (a, method) in METHODS.items():
                if a != acq:
                    continue
                D = est if method is None else mx.denoise(basis_U, est, method=method, S=basis_S, noise_var=var)
                res["error"][name].append(_relative_error(D, B))
                if keep is not None and i == int(np.argmin(scales)):
                    textures[name] = D[keep].copy()
    if keep is not None:
        textures["ground truth"] = B[keep].copy()
        res["textures"] = textures
    return res


def time_to_error(times, errors, target: float) -> float | None:
    """Shortest time whose error reaches ``target``, log-log interpolated; None if none does.

    Parameters
    ----------
    times, errors : sequences of float
        One entry per exposure scale (any order).
    """
    order = np.argsort(times)
    t = np.log(np.asarray(times, dtype=np.float64)[order])
    e = np.log(np.asarray(errors, dtype=np.float64)[order])
    goal = np.log(target)
    ok = np.flatnonzero(e <= goal)
    if not ok.size:
        return None
    j = ok[0]
    if j == 0:
        return float(np.exp(t[0]))  # already there at the shortest time studied (an upper bound)
    # Between the last miss and the first hit.
    f = (goal - e[j - 1]) / (e[j] - e[j - 1])
    return float(np.exp(t[j - 1] + f * (t[j] - t[j - 1])))


#: Tolerances of the sensitivity table ("equal error" = within this fraction of the reference).
SENSITIVITY = (0.05, 0.1, 0.25, 0.5, 1.0)


def _fraction(c: dict, meth: str, target: float, t_ref: float) -> float | None:
    t = time_to_error(c["time"][METHODS[meth][0]], c["error"][meth], target)
    return None if t is None else t / t_ref


def _leave_one_out_basis(fits: dict, test: str, k: int, seed: int):
    from ..basis import merge

    parts = [cm.U * cm.S.astype(np.float32) for name, cm in fits.items() if name != test]
    return merge(parts, min(k, sum(p.shape[1] for p in parts), parts[0].shape[0]), rng=seed)


def acquisition_time(
    btfs,
    *,
    lights: int,
    rank: int = 128,
    k: int = 256,
    camera=None,
    scales=SCALES,
    tolerance: float = 0.1,
    rng=0,
    figure_material: str | None = None,
    progress: bool = True,
    **deprecated,
) -> dict:
    """Acquisition time at equal error, single-light against multiplexed + denoising, per material.

    Parameters
    ----------
    btfs : sequence of Btf
        The database (each with ``meta["kind"]``), all on one sampling whose
        rows are ``light + lights * view``.
    lights : int
        Lights per view (Dome II: 198).
    rank : int
        Linear-Y fit rank of each material (the basis' training factors).
    k : int
        Basis size.
    camera : Camera, optional
        Default :class:`~linbtf.acquisition.multiplex.Camera` ().
    scales : sequence of float
        Exposure factors on the auto exposures.
    tolerance : float
        Equal error means at most ``(1 + tolerance)`` times the reference.
    rng : numpy.random.Generator or int
        Random state of the fits, the bases and the capture noise
        (:func:`linbtf.rng.as_generator`; formerly ``seed=``).
    figure_material : str, optional
        Material whose textures are kept for the Figure-6 panel (default the
        first leather).

    Returns
    -------
    dict
    """
    from tqdm.auto import tqdm

    from ..model import fit

    seed = _seed(rng, deprecated, "acquisition_time")
    camera = mx.Camera() if camera is None else camera
    if 1.0 not in scales:
        raise ShapeError(f"the time factors {scales} must include 1 (the reference: one full exposure)")
    btfs = list(btfs)
    Y, fits, kind_of = {}, {}, {}
    for btf in tqdm(btfs, desc="linear-Y fits", unit="material", disable=not progress):
        conv = btf.to_color_model("yuv")
        Y[btf.name] = np.ascontiguousarray(conv.matrix("Y"))
        fits[btf.name] = fit(conv, min(rank, btf.n, btf.m), channel="Y", color_model="yuv", rng=seed)["Y"]
        kind_of[btf.name] = btf.meta.get("kind", "?")
    if len(Y) < 2:
        raise ShapeError("the time experiment needs at least two materials (one to test, the others for the basis)")
    if figure_material is None:
        figure_material = next((nm for nm, kd in kind_of.items() if kd == "leather"), next(iter(Y)))
    samp = btfs[0].sampling
    keep = int(samp.nearest(np.array([0.6, 0.0, 0.8]), np.array([0.0, 0.0, 1.0])))
    M = mx.pattern_matrix(lights)
    out = {
        "lights": lights,
        "blocks": mx.block_orders(lights),
        "rank": rank,
        "k": k,
        "tolerance": tolerance,
        "scales": list(map(float, scales)),
        "camera": _camera_dict(camera),
        "materials": {},
    }
    textures = None
    for i, (name, B) in enumerate(tqdm(Y.items(), desc="acquisitions", unit="material", disable=not progress)):
        U, S = _leave_one_out_basis(fits, name, k, seed)
        c = curves(
            B,
            lights,
            U,
            S,
            camera,
            scales,
            M=M,
            rng=np.random.SeedSequence([seed, i]),
            keep=keep if name == figure_material else None,
        )
        if "textures" in c:
            textures = {
                "material": name,
                "row": keep,
                "shape": btfs[i].shape,
                "scale": float(min(scales)),
                "images": c.pop("textures"),
            }
        full = c["scales"]["single"].index(1.0)
        t_ref = c["time"]["single"][full]
        e_ref = c["error"]["single+project"][full]
        entry = {
            "kind": kind_of[name],
            **c,
            "basis_projection_error": _relative_error(U @ (U.T @ B), B),
            "reference_error": e_ref,
            "reference_time": t_ref,
            "time_fraction": {},
            "fails": [],
        }
        for meth in METHODS:
            acq = METHODS[meth][0]
            t = time_to_error(c["time"][acq], c["error"][meth], e_ref * (1 + tolerance))
            entry["time_fraction"][meth] = None if t is None else t / t_ref
            if t is None:
                entry["fails"].append(meth)
        # How much the verdict depends on what "equal" means.
        entry["time_fraction_by_tolerance"] = {
            str(tol): {meth: _fraction(c, meth, e_ref * (1 + tol), t_ref) for meth in METHODS} for tol in SENSITIVITY
        }
        out["materials"][name] = entry
    out["figure6"] = textures
    return out


def _camera_dict(camera) -> dict:
    from dataclasses import asdict

    return {**asdict(camera), "gain_e_per_dn": camera.gain, "floor_variance_e2": camera.floor_variance}


# -- 3. real photographs ------------------------------------------------------------------------------
def real_photographs(
    folder,
    *,
    objects=None,
    drop_light: int = 11,
    k: int = 4,
    camera=None,
    scales=SCALES,
    tolerance: float = 0.1,
    rng=0,
    **deprecated,
) -> dict:
    """The psm photographs: 11 lights with an order-11 S-matrix, simulated noise, a leave-one-out basis.

    Parameters
    ----------
    folder : path-like
        The psm folder (``shared/data/psm``).
    objects : sequence of str, optional
        Default every object but the chrome calibration sphere.
    drop_light : int
        The light left out (12 lights, order 11).
    k : int
        Basis size (the 11-entry reflectance vectors of these near-diffuse
        objects are close to rank 3).
    rng : numpy.random.Generator or int
        Random state of the capture noise (:func:`linbtf.rng.as_generator`;
        formerly ``seed=``).

    Returns
    -------
    dict
    """
    from ..io import load_psm, psm_objects

    seed = _seed(rng, deprecated, "real_photographs")
    camera = mx.Camera() if camera is None else camera
    names = [o for o in psm_objects(folder) if o != "chrome"] if objects is None else list(objects)
    Y, shapes = {}, {}
    for name in names:
        btf = load_psm(folder, name)
        rows = [r for r in range(btf.n) if r != drop_light]
        y = btf.to_color_model("yuv").matrix("Y")[rows]
        clean = ~btf.meta["saturated"][rows].any(axis=0)
        Y[name] = np.ascontiguousarray(np.maximum(y[:, clean], 0))  # YUV of [0, 1] RGB: Y >= 0 up to rounding
        shapes[name] = (btf.meta["image_shape"], btf.meta["pixels"][clean])
    lights = len(next(iter(Y.values())))
    M = mx.s_matrix(lights)
    out = {"lights": lights, "dropped_light": drop_light, "k": k, "objects": {}, "camera": _camera_dict(camera)}
    figure = None
    for i, (name, B) in enumerate(Y.items()):
        others = np.hstack([b for nm, b in Y.items() if nm != name]).astype(np.float64)
        Uo, So, _ = np.linalg.svd(others, full_matrices=False)
        U, S = Uo[:, :k].astype(np.float32), So[:k]
        c = curves(B, lights, U, S, camera, scales, M=M, rng=np.random.SeedSequence([seed, 100 + i]), keep=4)
        tex = c.pop("textures")
        full = c["scales"]["single"].index(1.0)
        t_ref, e_ref = c["time"]["single"][full], c["error"]["single+project"][full]
        entry = {
            **c,
            "pixels": int(B.shape[1]),
            "basis_projection_error": _relative_error(U @ (U.T @ B), B),
            "reference_error": e_ref,
            "reference_time": t_ref,
            "time_fraction": {},
        }
        for meth in METHODS:
            entry["time_fraction"][meth] = _fraction(c, meth, e_ref * (1 + tolerance), t_ref)
        entry["time_fraction_by_tolerance"] = {
            str(tol): {meth: _fraction(c, meth, e_ref * (1 + tol), t_ref) for meth in METHODS} for tol in SENSITIVITY
        }
        out["objects"][name] = entry
        if figure is None or name == "owl":
            figure = {
                "material": name,
                "row": 4,
                "image_shape": shapes[name][0],
                "pixels": shapes[name][1],
                "scale": float(min(scales)),
                "images": tex,
            }
    out["figure6"] = figure
    return out


def denoising_table(folder, *, ks=(6, 3), noise: float = 0.05, drop_light: int = 11, rng=0, **deprecated) -> dict:
    """Denoising against demultiplexing on the psm photographs, with Gaussian capture noise.

    Linear Y of each object (the 11 lights other than ``drop_light``, pixels
    clipped in any of them left out), captured one light at a time and under
    the order-11 S-matrix with Gaussian noise of ``noise`` times the object's
    mean; the demultiplexed images denoised with a basis of the other objects
    (exact SVD) by projection, shrinkage and ``auto``.

    Returns
    -------
    dict
        ``objects``: name -> {"single", "demultiplexed", "project k=6", ...,
        "auto k=6, estimated noise", ...} relative errors against the
        noise-free data (the last: the noise variance estimated from the
        demultiplexed data instead of the demultiplexing's own).
    """
    from ..io import load_psm, psm_objects

    names = [o for o in psm_objects(folder) if o != "chrome"]
    Y = {}
    for name in names:
        btf = load_psm(folder, name)
        rows = [r for r in range(btf.n) if r != drop_light]
        y = btf.to_color_model("yuv").matrix("Y")[rows]
        clean = ~btf.meta["saturated"][rows].any(axis=0)
        Y[name] = np.maximum(y[:, clean], 0).astype(np.float64)
    lights = len(next(iter(Y.values())))
    S = mx.s_matrix(lights)
    gen = as_generator(_seed(rng, deprecated, "denoising_table"))
    out = {"noise": noise, "lights": lights, "ks": list(ks), "objects": {}}
    for name, T in Y.items():
        others = np.hstack([b for nm, b in Y.items() if nm != name])
        Uo = np.linalg.svd(others, full_matrices=False)[0]
        sigma = noise * float(T.mean())
        single = T + sigma * gen.standard_normal(T.shape)
        D = mx.demultiplex(S, S @ T + sigma * gen.standard_normal(T.shape))
        var = mx.demultiplexed_variance(S, np.full(T.shape, sigma**2))
        row = {"single": _relative_error(single, T), "demultiplexed": _relative_error(D, T)}
        for k in ks:
            U = Uo[:, :k]
            for meth in ("project", "shrink", "auto"):
                row[f"{meth} k={k}"] = _relative_error(mx.denoise(U, D, method=meth, noise_var=var), T)
            # the same without the demultiplexing's variance: what an estimate from the data alone gives
            row[f"auto k={k}, estimated noise"] = _relative_error(mx.denoise(U, D, noise_var="estimate"), T)
        out["objects"][name] = row
    return out


# -- the experiment ---------------------------------------------------------------------------------
def run(
    out: str | os.PathLike,
    *,
    btfs=None,
    kinds=("wood", "leather", "fabric"),
    per_kind: int = 4,
    size: int = 24,
    turns: int = 3,
    rank: int = 128,
    k: int = 256,
    scales=SCALES,
    tolerance: float = 0.1,
    psm: str | os.PathLike | None = None,
    orders=(7, 15, 63, 255),
    rng=0,
    progress: bool = True,
    **deprecated,
) -> dict:
    """Run the experiment; write ``results.json``, ``gain.png``, ``time.png``, ``figure6*.png``, ``report.html``.

    Parameters
    ----------
    out : path-like
    btfs : list of Btf, optional
        The database (``meta["kind"]`` each; rows ``led + 198 * view``);
        default the synthetic one on Dome II with ``turns`` turns.
    kinds, per_kind, size, turns
        The synthetic database.
    rng : numpy.random.Generator or int
        Random state of every part (:func:`linbtf.rng.as_generator`;
        formerly ``seed=``, still accepted with a DeprecationWarning).
    rank, k
        Per-material linear-Y fit rank and basis size.
    scales : sequence of float
        Exposure factors on the auto exposures.
    tolerance : float
        "Equal error": within this fraction of the reference error.
    psm : path-like, optional
        The psm folder; default ``psm`` in ``$LINBTF_DATA``
        (:func:`linbtf.io.psm.default_folder`) if there, else the part is
        skipped and the results say so.
    orders : sequence of int
        S-matrix orders of the gain part.

    Returns
    -------
    dict
        The content of results.json.
    """
    from ..io.psm import default_folder
    from ..report import figures
    from ..report import multiplex as mfig
    from ..sampling import dome2
    from ..synth import iter_database

    seed = _seed(rng, deprecated, "experiments.multiplex.run")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {"paper": PAPER}

    gain = measured_gain(orders=orders, rng=rng)
    results["noise_gain"] = gain
    figures.save(mfig.gain_figure(gain), out / "gain.png")

    if btfs is None:
        samp = dome2(turns)
        btfs = iter_database(kinds=kinds, per_kind=per_kind, size=size, sampling=samp, rng=seed)
    btfs = list(btfs)
    if not btfs or btfs[0].sampling.grid is None:
        raise ShapeError("the database needs a tensor-grid sampling (lights x views), e.g. dome2")
    lights = btfs[0].sampling.grid[0]
    times = acquisition_time(
        btfs, lights=lights, rank=rank, k=k, scales=scales, tolerance=tolerance, rng=rng, progress=progress
    )
    sampling_name, n_pairs = btfs[0].sampling.name, btfs[0].n
    del btfs
    panel = times.pop("figure6")
    results["acquisition_time"] = times
    figures.save(mfig.time_figure(times), out / "time.png")
    if panel is not None:
        figures.save(
            mfig.figure6(panel, f"{panel['material']}, angle pair {panel['row']}, exposure x {panel['scale']:.3g}"),
            out / "figure6.png",
        )

    psm_folder = Path(psm) if psm is not None else default_folder()
    real = None
    if psm_folder is not None and psm_folder.is_dir():
        real = real_photographs(psm_folder, scales=scales, tolerance=tolerance, rng=rng)
        rpanel = real.pop("figure6")
        figures.save(
            mfig.figure6(
                rpanel,
                f"psm {rpanel['material']} (real photograph, simulated noise), light "
                f"{rpanel['row']}, exposure x {rpanel['scale']:.3g}",
            ),
            out / "figure6_psm.png",
        )
        for e in real["objects"].values():
            e.pop("scales", None)
        results["denoising_table"] = denoising_table(psm_folder, rng=rng)
    results["real_photographs"] = real if real is not None else {"skipped": f"no psm folder at {psm_folder}"}
    results["summary"] = summarise(times)
    results["config"] = {
        "sampling": sampling_name,
        "n": n_pairs,
        "size": size,
        "turns": turns,
        "kinds": list(kinds),
        "per_kind": per_kind,
        "rng": rng if isinstance(rng, (int, np.integer)) else type(rng).__name__,
        "seed": seed,
    }
    results["seconds"] = time.perf_counter() - t0
    _report(results, out, real is not None, panel is not None)
    from .._atomic import atomic_write

    with atomic_write(out / "results.json", "w") as fh:
        json.dump(results, fh, indent=1, default=_json_default)
    return results


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(type(o).__name__)  # the json module's protocol for a default hook


def summarise(times: dict) -> dict:
    """Median time fraction and failing materials per method."""
    out = {}
    for meth in METHODS:
        fr = [e["time_fraction"][meth] for e in times["materials"].values()]
        ok = [f for f in fr if f is not None]
        out[meth] = {
            "median_time_fraction": float(np.median(ok)) if ok else None,
            "median_saving": float(1 - np.median(ok)) if ok else None,
            "saving_range": [float(1 - max(ok)), float(1 - min(ok))] if ok else None,
            "fails": [nm for nm, e in times["materials"].items() if e["time_fraction"][meth] is None],
        }
    out["fails_by_tolerance"] = {
        str(tol): {
            meth: [
                nm for nm, e in times["materials"].items() if e["time_fraction_by_tolerance"][str(tol)][meth] is None
            ]
            for meth in ("multiplexed+project", "multiplexed+shrink", "multiplexed+auto")
        }
        for tol in SENSITIVITY
    }
    return out


def _report(results: dict, out: Path, with_real: bool, with_panel: bool) -> None:
    from ..report import Report

    g, t = results["noise_gain"], results["acquisition_time"]
    rep = Report("linbtf experiment: multiplexed acquisition (the paper's section 4.2)")
    rep.section("Noise gain of S-matrices against theory")
    rep.figure(
        "gain.png",
        caption="Left: signal-independent noise, measured against (n+1)/(2 sqrt n). Right: with photon "
        "noise, against chi; multiplexing loses below the dotted line.",
    )
    rep.table(
        ["order n", "measured", "predicted", "break-even chi"],
        [
            [n, e["measured"], e["predicted"], g["photon"][n]["break_even_chi"]]
            for n, e in g["signal_independent"].items()
        ],
    )
    rep.section(
        "Acquisition time at equal error (synthetic database)",
        text=f"{len(t['materials'])} materials on {results['config']['sampling']} (n = {results['config']['n']}); "
        f"{t['lights']} lights per view in S-matrix blocks {t['blocks']}; global linear-Y basis of "
        f"{t['k']} vectors from the other materials' rank-{t['rank']} fits. Reference: single lights at "
        f"full auto exposure, stored in the basis; equal error = within {t['tolerance']:.0%} of it.",
    )
    rep.figure("time.png", caption="Error against time, and time at equal error, per material.")
    rows = []
    for nm, e in t["materials"].items():
        f = e["time_fraction"]
        rows.append(
            [nm, e["kind"], e["reference_error"], e["basis_projection_error"]]
            + [
                ("fails" if f[m] is None else f[m])
                for m in (
                    "single+project",
                    "multiplexed+project",
                    "multiplexed+shrink",
                    "multiplexed+wiener",
                    "multiplexed+auto",
                )
            ]
        )
    rep.table(
        [
            "material",
            "kind",
            "reference error",
            "basis misfit",
            "single+proj time",
            "mux+proj time",
            "mux+shrink time",
            "mux+wiener time",
            "mux+auto time",
        ],
        rows,
    )
    if with_panel:
        rep.figure(
            "figure6.png", caption="Demultiplexed, ground truth and denoised textures (cf. the paper's Figure 6)."
        )
    if with_real:
        r = results["real_photographs"]
        rep.section("Real photographs (psm, 11 lights, order-11 S-matrix, simulated noise)")
        rep.table(
            ["object", "pixels", "reference error", "mux+proj time", "mux+shrink time", "mux+auto time"],
            [
                [
                    nm,
                    e["pixels"],
                    e["reference_error"],
                    e["time_fraction"]["multiplexed+project"] or "fails",
                    e["time_fraction"]["multiplexed+shrink"] or "fails",
                    e["time_fraction"]["multiplexed+auto"] or "fails",
                ]
                for nm, e in r["objects"].items()
            ],
        )
        d = results.get("denoising_table")
        if d:
            cols = list(next(iter(d["objects"].values())))
            rep.paragraph(
                f"Denoising on psm, the setting of issue 15: linear Y of 11 lights, order-11 S-matrix, "
                f"Gaussian noise of {d['noise']:.0%} of the mean, a basis of the other objects; relative "
                "errors."
            )
            rep.table(["object"] + cols, [[nm] + [e[c] for c in cols] for nm, e in d["objects"].items()])
        rep.figure("figure6_psm.png", caption="A real photograph: demultiplexed, ground truth, denoised.")
    rep.paragraph("The paper: " + "; ".join(f"{k}: {v}" for k, v in results["paper"].items()), css="note")
    rep.paragraph(f"Wall time {results['seconds']:.0f} s.", css="note")
    rep.write(out / "report.html")
