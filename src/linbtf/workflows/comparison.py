"""Two BTFs or models compared as a user sees them: in linear RGB, per channel, texture and texel.

Both sides are decoded to linear RGB with :func:`linbtf.color.decode_rgb`
(a model from its factors, a rank at a time if asked) and compared against the
first, the reference:

``relative_error[c]``
    ``||A_c - B_c||_F / ||A_c||_F`` per RGB channel, and ``"RGB"`` over all
    three (den Brok et al. 2015, section 4's measure, in linear RGB).
``psnr[c]``
    ``10 log10(peak_c^2 / MSE_c)`` in dB, peak the reference channel's range
    (max - min), as :meth:`linbtf.model.LinearModel.psnr`.
``rmse_log_y``
    The root mean square difference of ``log(Y + eps)`` (eps =
    :data:`linbtf.color.EPS`), Y the luminance of the UBO2014 YUV matrix.
    Unlike a relative error of log Y it does not change when both sides are
    scaled by the same exposure (up to eps).
``fitted_channel_error``
    The relative error ``||A_c - B_c||_F / ||A_c||_F`` in the channels a
    model is fitted in: the candidate model's colour model and channels
    (evaluated from its factors), or, for a BTF candidate or an RGB model, the
    default log model's (``ubo2014``: log Y, U/Y, V/Y; negative candidate
    values floored at 0). Beside ``relative_error`` (linear RGB) it shows
    what a colour choice costs: ``linbtf fit`` reports this one, a viewer shows
    the other.
``texture_errors``
    The relative RGB error of every row (angle pair), shape (n,).
``texel_errors``
    The relative RGB error of every column (texel), shape (m,): the error map.

Policy for values below zero: a lossy model can decode to small negative
radiance. In the candidate (second) they are floored at zero before the log
(so ``log(eps)``) and counted in ``floored``; in the reference (measured
data) a negative value is an error naming the source and its first position.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..btf import Btf
from ..color import EPS, RGB_TO_YUV, decode_rgb, rounding_floor
from ..color import first_negative as _first_negative
from ..errors import ArgumentError, ColorError, ShapeError
from ..linalg import psnr as linalg_psnr
from ..model import LinearModel, rank_value

__all__ = ["compare", "Comparison", "load_rgb", "first_negative", "read_appearance", "linear_errors"]

_ROWS = 1 << 22  # entries per decoded block: bounded memory whatever the BTF's size


@dataclass
class Comparison:
    """The result of :func:`compare` (all errors of ``candidate`` against ``reference``).

    Attributes
    ----------
    reference, candidate : str
        Names (file paths where files were given).
    relative_error : dict[str, float]
        ``R``, ``G``, ``B`` and ``RGB``.
    psnr : dict[str, float]
        dB per channel.
    rmse_log_y : float
    texture_errors : ndarray, shape (n,)
    texel_errors : ndarray, shape (m,)
        NaN where the reference texel is black (no relative error).
    log_y_errors : ndarray, shape (m,)
        RMS log Y difference of every texel.
    floored : int
        Negative candidate values floored at zero (see the module's policy).
    fitted_channel_error : dict
        ``{"color_model": ..., "relative_error": {channel: value}}`` (see the module).
    rank : int, list of int or None
        Rank the candidate model was evaluated at: one int where every channel has the same,
        else one per channel in channel order (21/1/1: ``[21, 1, 1]``, as ``evaluate`` reports
        it); None for a BTF.
    function_file : dict or None
        For a ``.ptm``/``.rti``/Relight candidate (:func:`function_at`): ``{"lights", "exposure",
        "exposure_from", "best_fit_exposure"}``, how it was evaluated (the last: the exposure at which
        its values fit the reference best in least squares).
    """

    reference: str
    candidate: str
    relative_error: dict
    psnr: dict
    rmse_log_y: float
    texture_errors: np.ndarray
    texel_errors: np.ndarray
    log_y_errors: np.ndarray
    floored: int = 0
    rank: int | list | None = None
    function_file: dict | None = None
    shape: tuple = ()
    layout: object = field(default=None, repr=False)
    fitted_channel_error: dict = field(default_factory=dict)

    def to_dict(self, *, arrays: bool = True) -> dict:
        """JSON-able summary; ``arrays`` adds the per-texture errors (n values)."""
        worst = int(np.nanargmax(self.texture_errors)) if self.texture_errors.size else None
        out = {
            "reference": self.reference,
            "candidate": self.candidate,
            "rank": self.rank,
            "function_file": self.function_file,
            "relative_error": self.relative_error,
            "psnr_db": self.psnr,
            "rmse_log_y": self.rmse_log_y,
            "floored_negative_values": self.floored,
            "texture_error": {
                "median": float(np.nanmedian(self.texture_errors)),
                "max": float(np.nanmax(self.texture_errors)),
                "worst_row": worst,
            },
            "texel_error": {
                "median": float(np.nanmedian(self.texel_errors)),
                "max": float(np.nanmax(self.texel_errors)),
                "black_reference_texels": int(np.isnan(self.texel_errors).sum()),
            },
        }
        if self.fitted_channel_error:
            out["fitted_channel_error"] = self.fitted_channel_error
        if arrays:
            out["texture_errors"] = [float(v) for v in self.texture_errors]
        return out

    def lines(self) -> list[str]:
        """The human-readable report of ``linbtf compare`` (and the verbs that compare to a reference)."""
        rel = ", ".join(f"{c} {v:.4g}" for c, v in self.relative_error.items())
        ps = ", ".join(f"{c} {v:.2f}" for c, v in self.psnr.items())
        d = self.to_dict(arrays=False)
        out = []
        f = self.function_file
        if f:
            out.append(
                f"the file's function at the reference's {f['lights']} lights, exposure {f['exposure']:.4g} "
                f"divided out ({f['exposure_from']})"
            )
            best = f.get("best_fit_exposure")
            if best and abs(best / f["exposure"] - 1) > 0.05:
                out.append(
                    f"(the file's values fit the reference best at exposure {best:.4g}: give --exposure {best:.4g} "
                    "if it was written at that one, e.g. exported from a model of this capture)"
                )
        out.append(f"relative error: {rel}")
        if self.fitted_channel_error:
            fc = self.fitted_channel_error
            out.append(
                f"relative error in the fitted channels ({fc['color_model']}): "
                + ", ".join(f"{c} {v:.4g}" for c, v in fc["relative_error"].items())
            )
        out += [
            f"PSNR (dB): {ps}",
            f"RMSE of log Y: {self.rmse_log_y:.4g}",
            f"per texture: median {d['texture_error']['median']:.4g}, max {d['texture_error']['max']:.4g} "
            f"(row {d['texture_error']['worst_row']})",
            f"per texel: median {d['texel_error']['median']:.4g}, max {d['texel_error']['max']:.4g}"
            + (
                f" ({d['texel_error']['black_reference_texels']} texels black in the reference left out)"
                if d["texel_error"]["black_reference_texels"]
                else ""
            ),
        ]
        if self.floored:
            out.append(f"{self.floored} negative candidate value(s) floored at 0 (lossy model; see the policy)")
        return out

    def write_maps(self, folder: str | os.PathLike, *, vmax: float | None = None) -> list[Path]:
        """Error maps as PNG in ``folder``: ``relative_error.png`` and ``log_y_error.png``.

        Each is the per-texel error in the source image (masked pixels back in
        place, the rest blank), drawn with a colour bar whose scale is stated.

        Parameters
        ----------
        folder : path-like
        vmax : float, optional
            Top of both colour scales (so that the maps of several
            candidates compare); default each map's own 99.5th percentile.
        """
        if vmax is not None and not (np.isfinite(vmax) and vmax > 0):
            raise ArgumentError(f"vmax must be a positive number, got {vmax!r}")
        from ..report.figures import save
        from .layout import to_image

        folder = Path(folder)
        written = []
        for name, values, label in (
            ("relative_error.png", self.texel_errors, "relative RGB error"),
            ("log_y_error.png", self.log_y_errors, "RMS difference of log Y"),
        ):
            image = to_image(values.astype(np.float64), self.layout, fill=np.nan)
            fig = error_map_figure(
                image, label, title=f"{Path(self.candidate).name} vs {Path(self.reference).name}", vmax=vmax
            )
            save(fig, folder / name)
            written.append(folder / name)
        return written


def error_map_figure(image: np.ndarray, label: str, *, title: str = "", vmax: float | None = None):
    """One error map (H, W) with a colour bar labelled ``label``; NaN pixels (outside a mask) blank."""
    from ..report.figures import pyplot

    plt = pyplot()
    h, w = image.shape
    scale = 4.0 / max(h, w) ** 0.5 if max(h, w) > 0 else 1.0
    fig, ax = plt.subplots(figsize=(max(3.0, min(8.0, w * scale / 4 + 1.2)), max(2.4, min(8.0, h * scale / 4))))
    finite = image[np.isfinite(image)]
    top = vmax if vmax is not None else (float(np.percentile(finite, 99.5)) if finite.size else 1.0)
    im = ax.imshow(image, cmap="magma", vmin=0.0, vmax=top if top > 0 else 1.0, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    cb = fig.colorbar(im, ax=ax, shrink=0.85)
    cb.set_label(
        f"{label} (99.5th percentile = top of the scale)"
        if vmax is None
        else f"{label} (top of the scale: {vmax:g}, given)",
        fontsize=8,
    )
    return fig


def read_appearance(obj, *, what: str = "input"):
    """A BTF or a model, from a file or as given: (object, name). The one reader of compare and export.

    A ``.btf`` file is read as its model (evaluated from the factors, never
    expanded into a float copy first; an FMF file with reduced dynamic range,
    whose factors model log values, as its BTF); a Zarr store or ``.npz`` whole; a
    basis is refused (it has no texels). A capture file of ``linbtf multiplex
    simulate`` gives, as ``what="the reference"``, its noise-free images
    (:meth:`linbtf.io.captures.Captures.truth_btf`); elsewhere it is refused
    with the command that demultiplexes it.
    """
    from ..basis import Basis

    if isinstance(obj, (Btf, LinearModel)):
        return obj, obj.name
    if isinstance(obj, (str, os.PathLike)):
        from .. import io

        fmt = io.detect(obj)
        if fmt == "npz" and io.files.capture_kind(obj) == "captures":
            if what != "the reference":
                raise ArgumentError(
                    f"{obj}: a multiplexed capture file; {what} needs single-light images: run "
                    f"'linbtf multiplex demux {obj} -o images.npz' and use that"
                )
            # as the reference: the noise-free images a simulated capture keeps, to compare a demux with
            return io.read_captures(obj).truth_btf(), str(obj)
        if fmt == "btf" and not (io.open_btf(obj).fmf or {}).get("dynamic_range_reduced"):
            got = io.read(obj, kind="model")
        else:  # the factors of a dynamic-range-reduced FMF model log values: its BTF (the values) instead
            got = io.read(obj)
        if isinstance(got, Basis):
            raise ArgumentError(f"{obj}: holds a basis, which has no texels; {what} needs a BTF or a model")
        return got, str(obj)
    raise ArgumentError(f"{what}: expected a file, a Btf or a LinearModel, got {type(obj).__name__}")


#: Files that hold a function of the light per pixel (``io.detect`` names): compare evaluates them at the
#: reference's own lights and pixels, as ``export --light`` evaluates them at one.
FUNCTION_FILES = ("ptm", "rti", "relight")


def _function_format(obj) -> str | None:
    """The :data:`FUNCTION_FILES` format of a path (None: anything else, or unreadable)."""
    if not isinstance(obj, (str, os.PathLike)):
        return None
    from .. import io
    from ..errors import LinbtfError

    try:
        fmt = io.detect(obj)
    except LinbtfError:  # unreadable: read_appearance names what is wrong
        return None
    return fmt if fmt in FUNCTION_FILES else None


def function_at(
    path, reference, *, reference_name: str = "the reference", exposure: float | None = None, exposure_from=None
) -> Btf:
    """A ``.ptm``/``.rti``/Relight file evaluated at the reference's lights and pixels (linear RGB).

    Such a file is a function of the light per pixel of one image, not samples: it is read at the
    reference's own lights (:func:`linbtf.io.rti.read_rti_btf`, :func:`linbtf.io.relight.read_relight_btf`:
    the display values as the RTI viewers compute them, decoded from sRGB), divided by the exposure
    the file was written at, and, for a masked capture (photographs imported with their object mask),
    read at the reference's pixels of the image (negative values 0, as the readers decode them). What
    ``linbtf export --format rti`` or ``view --format relight`` lost is then measured against the
    capture.

    Parameters
    ----------
    path : path-like
        The file (a Relight folder or its ``info.json``).
    reference : Btf or LinearModel
        One view, the file's (the normal for ``.ptm``/``.rti``; the one a Relight folder records).
    reference_name : str
        Names the reference in errors.
    exposure : float, optional
        The exposure the file's values were written at. Default: the one a Relight folder
        records (``info["linbtf"]["exposure"]``); for ``.ptm``/``.rti``, which have no place
        for it, the reference's capture exposure (:func:`linbtf.render.capture_exposure`),
        which ``export`` uses by default.
    exposure_from : str, optional
        What a given ``exposure`` is, as the report says it (default ``"given"``).

    Returns
    -------
    Btf
        On the reference's sampling and columns, ``color_model="rgb"``; ``meta["exposure"]``
        and ``meta["exposure_from"]`` say which exposure was divided out.

    Raises
    ------
    ShapeError
        A reference of another view or of several, or from an image of another size.
    """
    from ..io.files import DEFAULT_MAX_BYTES
    from ..io.relight import read_relight_btf
    from ..io.rti import read_rti_btf
    from .layout import image_layout

    fmt = _function_format(path)
    if fmt is None:
        raise ArgumentError(f"{path}: not a .ptm, .rti or Relight folder (a function of the light)")
    s = reference.sampling
    read = read_relight_btf if fmt == "relight" else read_rti_btf
    got = read(path, lights=s.light, max_bytes=DEFAULT_MAX_BYTES)
    view = got.sampling.view[0]
    if not np.allclose(s.view, view, atol=1e-5):
        raise ShapeError(
            f"{path}: a function of the light seen from one view ({', '.join(f'{v:.3g}' for v in view)}); "
            f"{reference_name} has {len(np.unique(np.round(s.view, 5), axis=0))} view(s), not that one alone"
        )
    (H, W), pixels = image_layout(reference)
    h, w = got.shape
    if (h, w) != (H, W):
        raise ShapeError(f"{path}: a {w} x {h} image; {reference_name} is from a {W} x {H} image")
    recorded = got.meta.get("written_exposure")  # a Relight folder linbtf wrote records it
    if exposure is not None:
        if not (np.isfinite(exposure) and exposure > 0):
            raise ArgumentError(f"exposure must be a positive number, got {exposure!r}")
        frm = exposure_from or "given"
    elif recorded is not None:
        exposure, frm = float(recorded), "the file"
    else:
        from ..render import capture_exposure

        exposure, frm = capture_exposure(reference), "the reference's capture exposure, export's default"
    data = (got.data if pixels is None else got.data[:, :, pixels]) / np.float32(exposure)  # float32
    meta = dict(got.meta, exposure=float(exposure), exposure_from=frm)
    if pixels is not None:
        meta.update(pixels=pixels.tolist(), image_shape=[H, W])
    return Btf(data, s, tuple(reference.shape), color_model="rgb", name=got.name, meta=meta)


def first_negative(data: np.ndarray, channels) -> tuple[str, int, int, float] | None:
    """Deprecated: :func:`linbtf.color.first_negative` (its home, below the readers that use it)."""
    from ..deprecation import warn_renamed

    warn_renamed("linbtf.workflows.comparison.first_negative", "linbtf.color.first_negative")
    return _first_negative(data, channels)


def linear_errors(T, A) -> dict:
    """The measures of :func:`compare` for one linear channel: estimate A against the noise-free T.

    Parameters
    ----------
    T, A : array_like, shape (n, m)
        Linear radiance (Y, R, G or B), the same shape; NaN in A (saturated,
        with ``on_saturated="nan"``) counts as 0.

    Returns
    -------
    dict
        ``relative_error`` (:func:`linbtf.linalg.metrics.relative_difference`),
        ``psnr_db`` (peak: the range of T, as :func:`compare` has it),
        ``rmse_log`` and ``psnr_log_db`` of ``log(max(x, 0) + eps)``
        (:data:`linbtf.color.EPS`: a noisy negative value counts as black;
        peak: the range of log T).
    """
    from ..linalg.metrics import relative_difference

    T = np.asarray(T, dtype=np.float64)
    A = np.nan_to_num(np.asarray(A, dtype=np.float64))
    mse = float(np.mean((A - T) ** 2))
    lt, la = np.log(np.maximum(T, 0.0) + EPS), np.log(np.maximum(A, 0.0) + EPS)
    mse_log = float(np.mean((la - lt) ** 2))
    return {
        "relative_error": relative_difference(T, A),
        "psnr_db": float(linalg_psnr(mse, float(T.max() - T.min()))),
        "rmse_log": float(np.sqrt(mse_log)),
        "psnr_log_db": float(linalg_psnr(mse_log, float(lt.max() - lt.min()))),
    }


def load_rgb(obj, *, rank=None, rows=None) -> np.ndarray:
    """Linear RGB of a BTF or a model, shape (3, n, m) float32 (or the given ``rows``).

    Parameters
    ----------
    obj : Btf or LinearModel
    rank : int or sequence of int, optional
        A model's first ``rank`` components, or per channel
        (:meth:`~linbtf.model.LinearModel.channel_ranks`; default: each channel's own); refused for a BTF.
    rows : array_like of int, optional
        Angle pairs to decode (default all).

    Returns
    -------
    ndarray, float32
        Unclamped: a lossy model may give small negative values; only values within the rounding of
        the decoding (:func:`linbtf.color.rounding_floor`, at the whole array's peak) count as zero.
    """
    if isinstance(obj, LinearModel):
        ranks = obj.channel_ranks(rank)
        channels = obj.channel_names
        n = obj.sampling.n
    elif isinstance(obj, Btf):
        if rank is not None:
            raise ArgumentError(f"{obj.name}: --rank applies to a model, not to a BTF (it has no components)")
        channels = obj.channels
        n = obj.n
    else:
        raise ArgumentError(f"expected a Btf or a LinearModel, got {type(obj).__name__}")
    if obj.color_model == "custom":
        raise ColorError(f"{obj.name}: custom channels {channels} have no colour to compare or show")
    rows = np.arange(n) if rows is None else np.asarray(rows, dtype=np.int64).reshape(-1)
    m = obj.shape[0] * obj.shape[1]
    out = np.empty((3, rows.size, m), dtype=np.float32)
    step = max(1, _ROWS // max(1, m))
    for lo in range(0, rows.size, step):
        sel = rows[lo : lo + step]
        if isinstance(obj, LinearModel):
            vals = np.stack([_rows(obj.channels[ch], sel, ranks[ch]) for ch in channels])
        else:
            vals = obj.data[:, sel, :]
        out[:, lo : lo + step] = decode_rgb(vals, obj.color_model, channels, axis=0)
    if obj.color_model != "rgb":
        # Each block was floored at its own peak; the data's scale is the whole array's.
        out = rounding_floor(out)
    return out


def _rows(cm, rows, k: int) -> np.ndarray:
    """Rows of a channel's rank-k reconstruction, ``(U[rows, :k] S[:k]) V[:, :k]^T``."""
    return (cm.U[rows, :k] * cm.S[:k]) @ cm.V[:, :k].T


def _relative(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """sqrt(num / den), NaN where den is 0."""
    out = np.full(num.shape, np.nan)
    ok = den > 0
    out[ok] = np.sqrt(num[ok] / den[ok])
    return out


def _log_y(rgb: np.ndarray) -> np.ndarray:
    y = np.tensordot(RGB_TO_YUV[0], rgb.astype(np.float64), axes=(0, 0))
    return np.log(np.maximum(y, 0.0) + EPS)


def fitted_channel_error(A: np.ndarray, candidate, B: np.ndarray, *, rank=None) -> dict:
    """The relative error in the fitting channels (see the module's ``fitted_channel_error``).

    ``A`` and ``B`` are the reference's and the candidate's linear RGB (3, n, m).
    """
    from ..color import COLOR_MODELS, convert

    model = isinstance(candidate, LinearModel) and candidate.color_model in ("yuv", "ubo2014")
    cm = candidate.color_model if model else "ubo2014"
    names = COLOR_MODELS[cm]
    channels = candidate.channel_names if model else names
    ranks = candidate.channel_ranks(rank) if model else {}
    num, den = np.zeros(len(channels)), np.zeros(len(channels))
    n, m = A.shape[1], A.shape[2]
    step = max(1, _ROWS // max(1, m))
    for lo in range(0, n, step):  # a block of rows at a time: bounded memory whatever the BTF's size
        sl = slice(lo, lo + step)
        ref = convert(np.maximum(A[:, sl], 0.0), "rgb", cm, axis=0)
        if model:
            cand = np.stack([_rows(candidate.channels[ch], sl, ranks[ch]) for ch in channels])
        else:
            cand = convert(np.maximum(B[:, sl], 0.0), "rgb", cm, axis=0)
        for i, ch in enumerate(channels):
            a = ref[names.index(ch)].astype(np.float64)
            num[i] += float(np.sum((a - cand[i]) ** 2))
            den[i] += float(np.sum(a**2))
    out = {ch: float(np.sqrt(num[i] / den[i])) if den[i] > 0 else float("inf") for i, ch in enumerate(channels)}
    return {"color_model": cm, "relative_error": out}


def compare(reference, candidate, *, rank=None, exposure: float | None = None) -> Comparison:
    """Compare ``candidate`` against ``reference`` in linear RGB (see the module for the measures).

    Parameters
    ----------
    reference, candidate : path-like, Btf or LinearModel
        Files of any readable format or objects; same sampling size and
        spatial shape. A ``.btf`` file is evaluated from its factors.
    rank : int or sequence of int, optional
        Evaluate a candidate model at its first ``rank`` components, or per channel (e.g.
        ``(21, 1, 1)``; :meth:`~linbtf.model.LinearModel.channel_ranks`). Default: each
        channel at its own rank.
    exposure : float, optional
        A ``.ptm``/``.rti``/Relight candidate, a function of the light, is evaluated at the
        reference's lights and pixels (:func:`function_at`, whose ``exposure`` this is).
        Refused for other candidates.

    Returns
    -------
    Comparison

    Raises
    ------
    ShapeError
        Sizes that differ, a rank for a BTF or beyond the model's.
    ColorError
        Negative values in the reference, naming it and the first position.

    Examples
    --------
    >>> import linbtf
    >>> btf = linbtf.synth.material("fabric", 8, sampling=linbtf.sampling.ubo2003(), rng=0)
    >>> coarse, fine = compare(btf, linbtf.fit(btf, 8)), compare(btf, linbtf.fit(btf, 64))
    >>> sorted(coarse.relative_error)
    ['B', 'G', 'R', 'RGB']
    >>> fine.relative_error["RGB"] < coarse.relative_error["RGB"]      # more components, less error
    True
    >>> c = compare("cat.npz", "cat-r6.npz")          # files work as well  # doctest: +SKIP
    """
    ref, ref_name = read_appearance(reference, what="the reference")
    function = _function_format(candidate) is not None
    if function:
        frm = None
        if exposure is None and _function_format(reference) is not None:
            # Read as a BTF, a function file holds its display values as they are: compare at that scale.
            exposure, frm = 1.0, "1: the reference is such a file too, its display values as they are"
        cand = function_at(candidate, ref, reference_name=ref_name, exposure=exposure, exposure_from=frm)
        cand_name = str(candidate)
    else:
        if exposure is not None:
            raise ArgumentError(
                "exposure applies to a .ptm, .rti or Relight candidate (the exposure its values were written at)"
            )
        cand, cand_name = read_appearance(candidate, what="the candidate")
    n_ref, n_cand = ref.sampling.n, cand.sampling.n
    if n_ref != n_cand or tuple(ref.shape) != tuple(cand.shape):
        raise ShapeError(
            f"{cand_name} ({n_cand} angle pairs, {cand.shape[1]} x {cand.shape[0]} texels) does not "
            f"match {ref_name} ({n_ref} angle pairs, {ref.shape[1]} x {ref.shape[0]} texels)"
        )
    if not (
        np.allclose(ref.sampling.light, cand.sampling.light, atol=1e-5)
        and np.allclose(ref.sampling.view, cand.sampling.view, atol=1e-5)
    ):
        raise ShapeError(f"{cand_name} and {ref_name} have {n_ref} angle pairs each but not the same directions")
    m = ref.shape[0] * ref.shape[1]
    A = load_rgb(ref, rows=None)
    bad = _first_negative(A, ("R", "G", "B"))
    if bad is not None and not isinstance(ref, LinearModel):
        ch, r, j, v = bad
        raise ColorError(
            f"{ref_name}: negative radiance {v:.6g} in the reference at channel {ch}, row {r}, "
            f"column {j} (texel x={j % ref.shape[1]}, y={j // ref.shape[1]})"
        )
    B = load_rgb(cand, rank=rank)
    ranks = cand.channel_ranks(rank) if isinstance(cand, LinearModel) else None
    floored = int((B < 0).sum())
    D = (A - B).astype(np.float64)
    A64 = A.astype(np.float64)
    rel, psnr = {}, {}
    for c, name in enumerate("RGB"):
        num, den = float(np.sum(D[c] ** 2)), float(np.sum(A64[c] ** 2))
        rel[name] = float(np.sqrt(num / den)) if den > 0 else float("inf")
        peak = float(A64[c].max() - A64[c].min())
        mse = num / D[c].size
        psnr[name] = float(linalg_psnr(mse, peak)) if peak > 0 else float("inf")  # a flat reference: no peak
    den_all = float(np.sum(A64**2))
    rel["RGB"] = float(np.sqrt(np.sum(D**2) / den_all)) if den_all > 0 else float("inf")
    # A texture or texel that is black in the reference has no relative error: NaN, left out of the
    # medians and maxima (its absolute error still counts in the channel errors above).
    tex = _relative(np.sum(D**2, axis=(0, 2)), np.sum(A64**2, axis=(0, 2)))
    texel = _relative(np.sum(D**2, axis=(0, 1)), np.sum(A64**2, axis=(0, 1)))
    # the least-squares exposure of a function file's values (a hint where the assumed one is off)
    bb, ba = (float(np.sum(np.square(B, dtype=np.float64))), float(np.sum(B * A64))) if function else (0.0, 0.0)
    del D, A64
    fitted = fitted_channel_error(A, cand, B, rank=rank)
    dl = _log_y(A) - _log_y(B)
    log_texel = np.sqrt(np.mean(dl**2, axis=0))
    return Comparison(
        reference=ref_name,
        candidate=cand_name,
        relative_error=rel,
        psnr=psnr,
        rmse_log_y=float(np.sqrt(np.mean(dl**2))),
        texture_errors=tex,
        texel_errors=texel,
        log_y_errors=log_texel,
        floored=floored,
        rank=rank_value(ranks) if ranks else None,
        function_file={
            "lights": int(cand.sampling.n),
            "exposure": cand.meta["exposure"],
            "exposure_from": cand.meta["exposure_from"],
            # B = values / e: the exposure e' at which values / e' is the least-squares fit to A
            "best_fit_exposure": float(cand.meta["exposure"] * bb / ba) if ba > 0 else None,
        }
        if function
        else None,
        shape=(n_ref, m),
        layout=ref,
        fitted_channel_error=fitted,
    )
