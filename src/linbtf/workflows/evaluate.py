"""Held-out evaluation: fit on some directions, predict the others, measure as a viewer sees it.

:func:`evaluate` splits a BTF's rows (angle pairs) into a training set and a
held-out set (:func:`parse_holdout`), fits :func:`linbtf.fit` on the training
rows and predicts every held-out (light, view) with
:func:`linbtf.render.texture` (``method`` passed through; ``None`` is
texture's own default). The same split is given to the baselines the RTI and
BTF communities use:

``ptm``
    the biquadratic polynomial texture map (Malzbender et al. 2001), fitted per
    pixel in linear RGB by least squares over the training lights;
``hsh2``, ``hsh3``
    hemispherical harmonics of order 2 and 3 (Gautron et al. 2004), likewise;
``nearest``
    the training image whose (light, view) is nearest (least sum of squared
    chord lengths, as :meth:`linbtf.sampling.Sampling.nearest`);
``knn``
    inverse-distance weighting of the k = 4 nearest training pairs by the sum
    of chord distances ``d = |l - l_i| + |v - v_i|``, weights ``1 / d**4``
    normalised, an exact match taking weight 1 (the method of the public
    Mitsuba 3 BTF plugin), in linear RGB.

PTM and HSH are functions of the light alone: they run only on one-view data
with at least as many training lights as coefficients (else they are skipped,
the reason recorded).

Measures, per held-out direction (each a texture of m texels):

``psnr``
    in 8-bit sRGB: linear RGB clipped to [0, 1] (no exposure applied; photographs
    are in [0, 1]), encoded with :func:`linbtf.color.srgb_encode`, rounded to codes
    0..255; ``10 log10(255**2 / MSE)`` over the texels' three channels (inf where equal);
``ssim``
    Wang et al. 2004 on the same 8-bit codes, per channel and averaged: a
    Gaussian window of 11 x 11 taps, sigma 1.5, K1 = 0.01, K2 = 0.03, L = 255,
    the SSIM map averaged over the window positions inside the image (the
    "valid" region of the paper's reference code; an image smaller than the
    window uses reflected borders). Masked photographs are laid back into their
    image (outside the mask 0 on both sides) and the map is averaged over the
    mask's pixels only;
``rel_error``
    ``||P - R||_F / ||R||_F`` in linear RGB, unclipped.

The means are the means over held-out directions of these per-direction values
(the mean PSNR in dB, not the PSNR of the pooled MSE); ``worst_psnr`` the
minimum.

Bytes per pixel, counted for what a renderer must hold, float32 throughout:
the model ``sum_c r_c * 4`` of coefficients plus its basis
``n_train * sum_c r_c * 4`` spread over the m pixels (``r_c`` each channel's
rank: the common rank, or the per-channel ranks of a tuple entry); PTM 6 x 3 x 4 = 72,
HSH2 4 x 3 x 4 = 48, HSH3 9 x 3 x 4 = 108; nearest and kNN every training image,
``n_train * 3 * 4``.

References
----------
.. [1] Z. Wang, A. C. Bovik, H. R. Sheikh, E. P. Simoncelli, "Image quality
   assessment: from error visibility to structural similarity", IEEE TIP 13(4), 2004.
.. [2] T. Malzbender, D. Gelb, H. Wolters, "Polynomial texture maps", SIGGRAPH 2001.
.. [3] P. Gautron, J. Krivanek, S. Pattanaik, K. Bouatouch, "A novel
   hemispherical basis for accurate and efficient rendering", EGSR 2004.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..btf import Btf
from ..errors import ArgumentError
from ..linalg import psnr

__all__ = [
    "evaluate",
    "Evaluation",
    "MethodResult",
    "parse_holdout",
    "psnr8",
    "ssim",
    "to_codes",
    "knn_weights",
    "normalize_ranks",
    "rank_label",
    "BASELINES",
    "choose_color_model",
    "LOO_BELOW",
]

#: The baselines :func:`evaluate` knows, in the order it reports them.
BASELINES = ("ptm", "hsh2", "hsh3", "nearest", "knn")
#: Coefficients per pixel and channel of the light-only fits.
_FIT_TERMS = {"ptm": 6, "hsh2": 4, "hsh3": 9}
#: kNN inverse-distance weighting: neighbours and power.
KNN_K, KNN_POWER = 4, 4.0
#: ``choose_color_model`` holds out every 5th row, or each row in turn below this many rows.
LOO_BELOW = 20


# -- metrics -----------------------------------------------------------------------------------------


def to_codes(linear) -> np.ndarray:
    """8-bit sRGB codes (float64 0..255) of linear RGB: clipped to [0, 1], sRGB-encoded, rounded."""
    from ..color import srgb_encode

    return np.round(255.0 * srgb_encode(linear))


def psnr8(reference, prediction) -> float:
    """PSNR in dB of two linear-RGB images in 8-bit sRGB (peak 255); inf where their codes agree."""
    return _codes_psnr(to_codes(reference), to_codes(prediction))


def _codes_psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(psnr(np.mean((a - b) ** 2), 255.0))


def _gaussian_window(size: int = 11, sigma: float = 1.5) -> np.ndarray:
    x = np.arange(size, dtype=np.float64) - (size - 1) / 2
    g = np.exp(-(x**2) / (2 * sigma**2))
    g /= g.sum()
    return g


def ssim(a, b, *, peak: float = 255.0, mask=None) -> float:
    """Mean SSIM (Wang et al. 2004) of two images (H, W) or (H, W, C), per channel then averaged.

    Gaussian window 11 x 11, sigma 1.5; K1 = 0.01, K2 = 0.03; ``peak`` the
    dynamic range L. The map is averaged over the window positions inside the
    image (the reference code's "valid" filtering); where an image side is
    shorter than the window the borders are reflected and every pixel counts.
    ``mask`` (H, W) of bool restricts the average to those pixels' windows.
    """
    from scipy.ndimage import correlate1d

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim not in (2, 3):
        raise ArgumentError(f"ssim takes two images of one shape (H, W[, C]), got {a.shape} and {b.shape}")
    if a.ndim == 2:
        a, b = a[..., None], b[..., None]
    g = _gaussian_window()
    r = (len(g) - 1) // 2
    H, W = a.shape[:2]
    crop = H >= len(g) and W >= len(g)

    def blur(x):
        return correlate1d(correlate1d(x, g, axis=0, mode="reflect"), g, axis=1, mode="reflect")

    c1, c2 = (0.01 * peak) ** 2, (0.03 * peak) ** 2
    keep = np.ones((H, W), dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(H, W)
    if crop:
        inner = np.zeros((H, W), dtype=bool)
        inner[r : H - r, r : W - r] = True
        keep = keep & inner if (keep & inner).any() else keep
    values = []
    for c in range(a.shape[2]):
        x, y = a[..., c], b[..., c]
        mx, my = blur(x), blur(y)
        sxx = blur(x * x) - mx * mx
        syy = blur(y * y) - my * my
        sxy = blur(x * y) - mx * my
        smap = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
        values.append(float(smap[keep].mean()))
    return float(np.mean(values))


def knn_weights(light, view, train_light, train_view, *, k: int = KNN_K, power: float = KNN_POWER):
    """The k nearest training pairs of one (light, view) and their inverse-distance weights.

    Distance: the sum of chord lengths ``|l - l_i| + |v - v_i|``; weights
    ``d**-power`` normalised to sum 1; a training pair at distance 0 (within
    1e-12) takes weight 1 and the others 0.

    Returns
    -------
    rows : ndarray of int, shape (min(k, n_train),)
        Indices into the training pairs, nearest first.
    weights : ndarray, shape (min(k, n_train),)
    """
    light = np.asarray(light, dtype=np.float64).reshape(3)
    view = np.asarray(view, dtype=np.float64).reshape(3)
    d = np.linalg.norm(np.asarray(train_light, dtype=np.float64) - light, axis=1) + np.linalg.norm(
        np.asarray(train_view, dtype=np.float64) - view, axis=1
    )
    k = min(int(k), d.size)
    rows = np.argsort(d, kind="stable")[:k]
    dk = d[rows]
    if dk[0] <= 1e-12:
        w = np.zeros(k)
        w[0] = 1.0
        return rows, w
    w = dk ** -float(power)
    return rows, w / w.sum()


# -- splits ------------------------------------------------------------------------------------------


def parse_holdout(spec: str, n: int, *, seed: int = 0) -> list[np.ndarray]:
    """The held-out rows of a spec, as a list of folds (each a sorted int array).

    ``every:K``
        rows 0, K, 2K, ... (every K-th, K >= 2): one fold;
    ``random:F``
        a fraction 0 < F < 1 of the rows (``round(F * n)``, at least 1), drawn
        with ``seed``: one fold, the same for the same seed;
    ``rows:I,J,...``
        these rows: one fold;
    ``loo``
        leave one out: n folds of one row each.

    Every fold leaves at least one row to train on.

    Raises
    ------
    ArgumentError
        A spec of none of these forms, or one that selects no row, every row
        or rows outside [0, n).
    """
    text = str(spec).strip()
    kind, _, arg = text.partition(":")
    kind = kind.strip().lower()
    form = "expected every:K, random:F, rows:I,J,... or loo"
    if n < 2:
        raise ArgumentError(f"--holdout {text!r}: {n} row(s); a split needs at least 2")
    if kind == "loo" and not arg:
        return [np.array([i]) for i in range(n)]
    if kind == "every":
        try:
            k = int(arg)
        except ValueError:
            raise ArgumentError(f"--holdout {text!r}: every:K takes an integer K >= 2") from None
        if k < 2:
            raise ArgumentError(f"--holdout {text!r}: every:K takes an integer K >= 2 (K = 1 holds out every row)")
        folds = [np.arange(0, n, k)]
    elif kind == "random":
        try:
            f = float(arg)
        except ValueError:
            raise ArgumentError(f"--holdout {text!r}: random:F takes a fraction 0 < F < 1") from None
        if not 0 < f < 1:
            raise ArgumentError(f"--holdout {text!r}: random:F takes a fraction 0 < F < 1")
        count = min(n - 1, max(1, int(round(f * n))))
        rng = np.random.default_rng(seed)
        folds = [np.sort(rng.choice(n, size=count, replace=False))]
    elif kind == "rows":
        try:
            rows = [int(p) for p in arg.replace(" ", ",").split(",") if p.strip()]
        except ValueError:
            raise ArgumentError(f"--holdout {text!r}: rows:I,J,... takes integer row indices") from None
        if not rows:
            raise ArgumentError(f"--holdout {text!r}: rows: names no row")
        bad = [r for r in rows if not 0 <= r < n]
        if bad:
            raise ArgumentError(f"--holdout {text!r}: row {bad[0]} outside [0, {n})")
        folds = [np.array(sorted(set(rows)))]
    else:
        raise ArgumentError(f"--holdout {text!r}: {form}")
    if folds[0].size >= n:
        raise ArgumentError(f"--holdout {text!r}: holds out all {n} rows; nothing is left to fit")
    return folds


# -- results -----------------------------------------------------------------------------------------


@dataclass(kw_only=True)
class MethodResult:
    """One method's held-out numbers.

    Attributes
    ----------
    name : str
        ``model r=9 rgb``, ``model r=21/1/1 ubo2014``, ``ptm``, ``hsh3``, ...
    kind : str
        ``model`` or the baseline's name.
    bytes_per_pixel : float or None
    rows : list[int]
        Held-out rows, in the order of the per-direction lists.
    psnr, ssim, rel_error : list[float]
        Per held-out row.
    rank, color_model : for a model (``rank`` an int, or a tuple of per-channel ranks)
    channel_ranks : list[int] or None
        For a tuple ``rank``: the ranks applied per channel (each capped at the fitted rank).
    skipped : str or None
        Why the method did not run (then the lists are empty).
    """

    name: str
    kind: str
    bytes_per_pixel: float | None = None
    rows: list = field(default_factory=list)
    psnr: list = field(default_factory=list)
    ssim: list = field(default_factory=list)
    rel_error: list = field(default_factory=list)
    rank: int | tuple | None = None
    color_model: str | None = None
    skipped: str | None = None
    channel_ranks: list | None = None

    @property
    def mean_psnr(self) -> float:
        return _mean(self.psnr)

    @property
    def mean_ssim(self) -> float:
        return _mean(self.ssim)

    @property
    def mean_rel_error(self) -> float:
        return _mean(self.rel_error)

    @property
    def worst_psnr(self) -> float:
        return float(min(self.psnr)) if self.psnr else float("nan")

    def to_json(self) -> dict:
        rank = list(self.rank) if isinstance(self.rank, tuple) else self.rank
        return {
            "name": self.name,
            "kind": self.kind,
            "rank": rank,
            "color_model": self.color_model,
            "channel_ranks": self.channel_ranks,
            "bytes_per_pixel": self.bytes_per_pixel,
            "skipped": self.skipped,
            "mean_psnr": _num(self.mean_psnr),
            "mean_ssim": _num(self.mean_ssim),
            "mean_rel_error": _num(self.mean_rel_error),
            "worst_psnr": _num(self.worst_psnr),
            "per_direction": [
                {"row": int(r), "psnr": _num(p), "ssim": _num(s), "rel_error": _num(e)}
                for r, p, s, e in zip(self.rows, self.psnr, self.ssim, self.rel_error)
            ],
        }


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def _num(v):
    """JSON has no inf/nan: inf as the string "inf", nan as null."""
    if v is None:
        return None
    v = float(v)
    if math.isnan(v):
        return None
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v


@dataclass(kw_only=True)
class Evaluation:
    """The result of :func:`evaluate`."""

    source: str
    holdout: str
    method: str | None
    n_rows: int
    texels: int
    folds: list
    light: np.ndarray = field(repr=False)
    view: np.ndarray = field(repr=False)
    results: list = field(default_factory=list)
    seed: int = 0

    @property
    def held_out(self) -> list[int]:
        return sorted({int(r) for f in self.folds for r in f})

    def result(self, name: str) -> MethodResult:
        for r in self.results:
            if r.name == name:
                return r
        raise ArgumentError(f"no method {name!r} evaluated; there are {[r.name for r in self.results]}")

    def to_json(self) -> dict:
        """Everything, per direction included; JSON-able (inf as "inf")."""
        return {
            "file": self.source,
            "holdout": self.holdout,
            "seed": self.seed,
            "render_method": self.method,
            "rows": self.n_rows,
            "texels": self.texels,
            "folds": len(self.folds),
            "held_out_rows": self.held_out,
            "directions": {
                str(r): {"light": [float(v) for v in self.light[r]], "view": [float(v) for v in self.view[r]]}
                for r in self.held_out
            },
            "methods": [r.to_json() for r in self.results],
        }

    def lines(self) -> list[str]:
        """The table of ``linbtf evaluate``: one line per method."""
        ho = len(self.held_out)
        out = [
            f"{self.source}: {ho} of {self.n_rows} directions held out ({self.holdout}"
            + (f", {len(self.folds)} folds" if len(self.folds) > 1 else "")
            + f"), {self.texels} texels"
            + (f", render method {self.method}" if self.method else ""),
            f"{'method':<22} {'bytes/px':>9} {'PSNR dB':>8} {'SSIM':>7} {'rel.err':>8} {'worst dB':>9}",
        ]
        for r in self.results:
            if r.skipped:
                out.append(f"{r.name:<22} skipped: {r.skipped}")
                continue
            out.append(
                f"{r.name:<22} {r.bytes_per_pixel:>9.1f} {_f(r.mean_psnr, 8, 2)} {_f(r.mean_ssim, 7, 4)} "
                f"{_f(r.mean_rel_error, 8, 4)} {_f(r.worst_psnr, 9, 2)}"
            )
        return out

    def figure(self):
        """Per-light PSNR on the light hemisphere: a polar scatter per method that ran.

        Radius the light's polar angle (degrees), angle its azimuth; training
        lights as small grey dots, held-out lights coloured by PSNR (one scale
        for all panels).
        """
        from ..report.figures import pyplot
        from ..sampling import cartesian_to_spherical

        plt = pyplot()
        ran = [r for r in self.results if not r.skipped]
        cols = min(4, max(1, len(ran)))
        rows = max(1, math.ceil(len(ran) / cols))
        # constrained layout: the panels' titles, azimuth labels and the colour bar do not overlap
        fig, axes = plt.subplots(
            rows,
            cols,
            subplot_kw={"projection": "polar"},
            figsize=(3.4 * cols + 1.0, 3.6 * rows + 0.3),
            squeeze=False,
            layout="constrained",
        )
        finite = [p for r in ran for p in r.psnr if np.isfinite(p)]
        lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
        if hi <= lo:
            hi = lo + 1.0
        train = np.setdiff1d(np.arange(self.n_rows), self.held_out)
        theta, phi = cartesian_to_spherical(self.light)
        theta = np.degrees(theta)
        sc = None
        for ax, r in zip(axes.flat, ran):
            ax.scatter(phi[train], theta[train], s=4, c="0.6", label="measured")
            rr = np.asarray(r.rows, dtype=int)
            vals = np.array([p if np.isfinite(p) else hi for p in r.psnr])
            sc = ax.scatter(
                phi[rr], theta[rr], s=28, c=vals, cmap="viridis", vmin=lo, vmax=hi, edgecolors="k", linewidths=0.3
            )
            ax.set_ylim(0, 90)
            ax.set_yticks([30, 60, 90])
            ax.tick_params(labelsize=6)
            ax.set_title(f"{r.name}\n{r.mean_psnr:.2f} dB mean", fontsize=8)
        for ax in list(axes.flat)[len(ran) :]:
            ax.set_axis_off()
        if sc is not None:
            cb = fig.colorbar(sc, ax=axes.ravel().tolist(), shrink=0.8, pad=0.04)
            cb.set_label("PSNR at the held-out light (dB, 8-bit sRGB)", fontsize=8)
        fig.suptitle(f"{Path(self.source).name}: held-out lights ({self.holdout})", fontsize=9)
        return fig

    def write_figure(self, path: str | os.PathLike) -> Path:
        from ..report.figures import save

        save(self.figure(), path)
        return Path(path)


def _f(v: float, width: int, digits: int) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return f"{'-':>{width}}"
    if math.isinf(v):
        return f"{'inf':>{width}}"
    return f"{v:>{width}.{digits}f}"


# -- evaluation --------------------------------------------------------------------------------------


def _check_names(names, known, what: str, *, expected: str = "one of") -> tuple[str, ...]:
    """``names`` as a tuple, each checked to be one of ``known`` (refused: ``what`` and the choices)."""
    names = tuple(names)
    for name in names:
        if name not in known:
            raise ArgumentError(f"{what} {name!r}: expected {expected} {tuple(known)}")
    return names


def _images(rgb_rows: np.ndarray, layout) -> tuple[np.ndarray, np.ndarray | None]:
    """(q, m, 3) texel values as (q, H, W, 3) images (0 outside a mask) and the mask (None: whole image)."""
    from .layout import image_layout

    (H, W), pixels = image_layout(layout)
    if pixels is None:
        return rgb_rows.reshape(rgb_rows.shape[0], H, W, 3), None
    out = np.zeros((rgb_rows.shape[0], H * W, 3))
    out[:, pixels] = rgb_rows
    mask = np.zeros(H * W, dtype=bool)
    mask[pixels] = True
    return out.reshape(-1, H, W, 3), mask.reshape(H, W)


@dataclass(frozen=True)
class _HeldOut:
    """What every method is scored against at some rows: built once by :func:`_held_out`, shared."""

    rows: np.ndarray
    linear: np.ndarray  # (q, m, 3) float64
    codes: np.ndarray  # its 8-bit sRGB codes
    code_images: np.ndarray  # (q, H, W, 3), 0 outside the mask
    mask: np.ndarray | None
    layout: object


def _held_out(rgb: np.ndarray, rows, layout) -> _HeldOut:
    """The reference of ``rows`` of linear RGB (3, n, m), in the spatial ``layout`` (a Btf or model)."""
    linear = np.moveaxis(rgb[:, rows], 0, -1).astype(np.float64)
    codes = to_codes(linear)
    # Code 0 is linear 0, so laying the codes into the image equals encoding the laid-out image.
    images, mask = _images(codes, layout)
    return _HeldOut(rows=rows, linear=linear, codes=codes, code_images=images, mask=mask, layout=layout)


def _score(result: MethodResult, held: _HeldOut, prediction: np.ndarray) -> None:
    """Append the per-row measures of predictions (q, m, 3) against the held-out reference."""
    codes = to_codes(prediction)
    images, _ = _images(codes, held.layout)
    for i, row in enumerate(held.rows):
        R, P = held.linear[i], prediction[i]
        den = float(np.sum(R**2))
        rel = float(np.sqrt(np.sum((P - R) ** 2) / den)) if den > 0 else float("inf")
        result.rows.append(int(row))
        result.psnr.append(_codes_psnr(held.codes[i], codes[i]))
        result.ssim.append(ssim(held.code_images[i], images[i], mask=held.mask))
        result.rel_error.append(rel)


def _single_view(view: np.ndarray) -> bool:
    v = np.round(view, 9)
    return bool((v == v[:1]).all())


def _fit_baseline(name: str, sampling, rgb, train, test):
    """Predicted (q, m, 3) linear RGB at the test rows, or the reason the baseline does not apply (str)."""
    from ..acquisition.sparse.baselines import hsh_basis, light_fit_operator, ptm_basis

    light, view = sampling.light, sampling.view
    if name in _FIT_TERMS:
        terms = _FIT_TERMS[name]
        if not _single_view(view):
            return "fits a function of the light for one view; the data has several views"
        if train.size < terms:
            return f"needs at least {terms} training lights, has {train.size}"
        F = ptm_basis(light) if name == "ptm" else hsh_basis(light, int(name[-1]))
        A = F[train]
        if np.linalg.matrix_rank(A) < terms:
            return f"the {train.size} training lights do not determine its {terms} coefficients"
        P = light_fit_operator(A, name)  # (terms, s)
        coef = np.einsum("ts,csm->ctm", P, rgb[:, train].astype(np.float64))
        pred = np.einsum("qt,ctm->qmc", F[test], coef)
        return pred
    measured = sampling.subset(train)
    out = np.empty((test.size, rgb.shape[2], 3))
    for i, row in enumerate(test):
        if name == "nearest":
            out[i] = rgb[:, train[measured.nearest(light[row], view[row])]].T
        else:
            rows, w = knn_weights(light[row], view[row], measured.light, measured.view)
            out[i] = np.einsum("a,cam->mc", w, rgb[:, train[rows]].astype(np.float64))
    return out


def _baseline_bytes(name: str, n_train: int) -> float:
    if name in _FIT_TERMS:
        return float(_FIT_TERMS[name] * 3 * 4)
    return float(n_train * 3 * 4)


def _model_bytes(coefficients: int, n_train: int, m: int) -> float:
    """Bytes per pixel of a model with ``coefficients`` per pixel (all channels) fitted to ``n_train`` rows.

    float32 coefficients plus the basis (``n_train`` x ``coefficients``) spread over the m pixels.
    """
    return float(coefficients * 4 + n_train * coefficients * 4 / m)


def _predict(model, sampling, rows, *, method=None) -> np.ndarray:
    """The model's linear RGB (q, m, 3) at the directions of ``rows`` of ``sampling``, rendered by
    :func:`linbtf.render.texture` (``method`` None: its default)."""
    from .. import render

    kw = {} if method is None else {"method": method}
    return np.stack(
        [render.texture(model, sampling.light[row], sampling.view[row], **kw).reshape(-1, 3) for row in rows]
    )


def normalize_ranks(ranks) -> list:
    """The model ranks of :func:`evaluate`, each an int or a tuple of per-channel ranks, deduplicated, in order.

    An entry is an int (every channel at that rank) or a sequence of ints
    (one rank per channel, in channel order, e.g. ``(21, 1, 1)`` for log Y,
    U/Y and V/Y of ``ubo2014``); a one-element sequence is that int. Sorted by
    the largest channel rank, a common rank before per-channel ones.

    Raises
    ------
    ArgumentError
        No entry, or an entry that is not an integer >= 1 (or a sequence of them).
    """
    out = []
    for entry in ranks:
        if isinstance(entry, (list, tuple, np.ndarray)):
            try:
                t = tuple(int(k) for k in entry)
            except (TypeError, ValueError):
                raise ArgumentError(f"per-channel ranks {entry!r}: integers, e.g. (21, 1, 1)") from None
            if not t or min(t) < 1:
                raise ArgumentError(f"per-channel ranks {entry!r}: each at least 1")
            value = t[0] if len(t) == 1 else t
        else:
            try:
                value = int(entry)
            except (TypeError, ValueError):
                raise ArgumentError(f"rank {entry!r}: an integer >= 1 or a tuple of them") from None
            if value < 1:
                raise ArgumentError(f"ranks must be integers >= 1, got {list(ranks)}")
        if value not in out:
            out.append(value)
    if not out:
        raise ArgumentError("no rank to evaluate")
    return sorted(out, key=lambda r: (_top(r), isinstance(r, tuple), r if isinstance(r, tuple) else ()))


def _top(rank) -> int:
    return max(rank) if isinstance(rank, tuple) else int(rank)


def rank_label(rank) -> str:
    """``9`` for a common rank, ``21/1/1`` for per-channel ranks (the form ``--rank`` takes)."""
    return "/".join(str(k) for k in rank) if isinstance(rank, tuple) else str(int(rank))


def evaluate(
    source,
    *,
    holdout: str = "every:5",
    ranks=(9,),
    color_models=("ubo2014",),
    method=None,
    baselines=BASELINES,
    seed: int = 0,
    fit_method: str = "auto",
    name: str | None = None,
    progress: bool = False,
) -> Evaluation:
    """Fit on the rows the holdout spec leaves, predict the held-out ones, measure every method.

    Parameters
    ----------
    source : Btf or path-like
        The data (a file is read as ``linbtf fit`` reads it); it must have a
        colour (not custom channels).
    holdout : str
        See :func:`parse_holdout` (``every:5``, ``random:0.2``, ``rows:1,5,9``, ``loo``).
    ranks : sequence of int or of tuples of int
        Model ranks; per colour model one fit at the largest (capped by the
        training rows and texels), evaluated at each rank. An entry may be a
        tuple of per-channel ranks in channel order (``(21, 1, 1)``: log Y at
        21, U/Y and V/Y at 1 for ``ubo2014``): the fit is then cut with
        :meth:`linbtf.LinearModel.truncate` to those ranks (each capped at the
        fitted rank) and evaluated with every channel at its own rank; its
        name shows them (``model r=21/1/1 ubo2014``), a tuple whose length is
        not the colour model's channel count is skipped with the reason.
    color_models : sequence of str
        Colour models of the fits (:data:`linbtf.color.COLOR_MODELS`); empty:
        the baselines alone.
    method : str or None
        Passed to :func:`linbtf.render.texture` (one of
        :data:`linbtf.render.METHODS`, checked when called); None: its default.
    baselines : sequence of str
        Some of :data:`BASELINES`.
    seed : int
        The draw of ``random:F``.
    fit_method : str
        The SVD method of :func:`linbtf.fit`.

    Returns
    -------
    Evaluation
    """
    from .. import render
    from ..color import COLOR_MODELS
    from ..model import fit

    if method is not None:
        _check_names((method,), render.METHODS, "--method")
    cms = _check_names(color_models, COLOR_MODELS, "colour model")
    bl = _check_names(baselines, BASELINES, "baseline", expected="some of")
    if not cms and not bl:
        raise ArgumentError("nothing to evaluate: no colour model and no baseline")
    ranks = normalize_ranks(ranks)
    if isinstance(source, Btf):
        btf, label = source, name or source.name
    else:
        from ..io.files import read_btf

        btf, label = read_btf(source), name or str(source)
    if btf.color_model == "custom":
        raise ArgumentError(f"{label}: custom channels {btf.channels} have no colour to evaluate")
    rgb = btf.to_color_model("rgb").data  # (3, n, m) float32
    folds = parse_holdout(holdout, btf.n, seed=seed)
    m = btf.m
    results: dict[str, MethodResult] = {}  # in the order of the first fold: the report's order

    def slot(key, **kw):
        if key not in results:
            results[key] = MethodResult(name=key, **kw)
        return results[key]

    from tqdm.auto import tqdm

    for test in tqdm(folds, desc="folds", disable=not progress or len(folds) == 1, leave=False):
        train = np.setdiff1d(np.arange(btf.n), test)
        held = _held_out(rgb, test, btf)
        sub = btf.subset(train)
        cap = min(train.size, m)
        top = min(max(_top(r) for r in ranks), cap)
        for cm in cms:
            model = fit(sub, top, color_model=cm, method=fit_method)
            if method == "smooth":  # the smoother chosen on the training photographs, as `linbtf fit` records it
                render.record_smooth_choice(model, sub)
            nch = len(model.channels)
            for r in ranks:
                key = f"model r={rank_label(r)} {cm}"
                res = slot(key, kind="model", rank=r, color_model=cm)
                if isinstance(r, tuple):
                    if len(r) != nch:
                        res.skipped = (
                            f"{len(r)} per-channel ranks for the {nch} channels ({', '.join(model.channels)}) of {cm}"
                        )
                        continue
                    used = tuple(min(k, cm_.rank) for k, cm_ in zip(r, model.channels.values()))
                    res.channel_ranks = list(used)
                    mod, total = model.truncate(list(used)), sum(used)
                else:
                    if r > cap:
                        res.skipped = f"rank {r} exceeds the {cap} training rows/texels"
                        continue
                    # The rank-r model itself (what `fit --rank r` gives a user), not the top fit read at
                    # rank r: the smooth model's leave-one-out choice is made on the model it renders, so a
                    # rank's numbers do not depend on the other ranks asked for.
                    mod, total = model.truncate(r), nch * r
                res.bytes_per_pixel = _model_bytes(total, train.size, m)
                _score(res, held, _predict(mod, btf.sampling, test, method=method))
        for b in bl:
            res = slot(b, kind=b)
            pred = _fit_baseline(b, btf.sampling, rgb, train, test)
            if isinstance(pred, str):
                res.skipped = pred
                continue
            res.bytes_per_pixel = _baseline_bytes(b, train.size)
            _score(res, held, pred)
    out = list(results.values())
    for r in out:
        if r.skipped:  # a fold that did run leaves no partial numbers behind
            r.rows, r.psnr, r.ssim, r.rel_error = [], [], [], []
    return Evaluation(
        source=label,
        holdout=str(holdout),
        method=method,
        n_rows=btf.n,
        texels=m,
        folds=[f.tolist() for f in folds],
        light=np.asarray(btf.sampling.light),
        view=np.asarray(btf.sampling.view),
        results=out,
        seed=seed,
    )


def choose_color_model(btf: Btf, rank: int, *, candidates=None, method=None, fit_method: str = "auto") -> dict:
    """The colour model whose fit predicts held-out directions best (``linbtf fit --color-model auto``).

    Holds out every 5th row (leave-one-out below :data:`LOO_BELOW` rows),
    fits each candidate at ``rank`` (capped by the training rows) on the rest
    and compares the mean relative error in linear RGB at the held-out
    directions (:func:`evaluate`'s ``rel_error``); the least wins.

    Returns
    -------
    dict
        ``chosen``, ``criterion``, ``holdout``, ``rank`` (the rank compared:
        ``rank`` capped by the training rows and texels) and ``candidates``
        (colour model -> mean held-out relative error).
    """
    from ..color import COLOR_MODELS

    cands = tuple(candidates) if candidates else tuple(COLOR_MODELS)
    holdout = "loo" if btf.n < LOO_BELOW else "every:5"
    n_train = btf.n - max(f.size for f in parse_holdout(holdout, btf.n))
    rank = min(int(rank), n_train, btf.m)
    ev = evaluate(
        btf, holdout=holdout, ranks=(rank,), color_models=cands, method=method, baselines=(), fit_method=fit_method
    )
    errors = {}
    for r in ev.results:
        errors[r.color_model] = None if r.skipped else r.mean_rel_error
    usable = {k: v for k, v in errors.items() if v is not None and np.isfinite(v)}
    if not usable:
        raise ArgumentError(
            f"{btf.name}: no colour model could be evaluated at rank {rank} "
            f"({ev.results[0].skipped if ev.results else 'no candidates'})"
        )
    chosen = min(usable, key=lambda k: (usable[k], cands.index(k)))
    return {
        "chosen": chosen,
        "criterion": "mean relative error in linear RGB at held-out directions",
        "holdout": holdout,
        "rank": int(rank),
        "render_method": method,
        "candidates": {k: (float(v) if v is not None else None) for k, v in errors.items()},
    }
