"""Multiplexed acquisition on files: simulate the captures of a BTF, demultiplex and denoise them.

What ``linbtf multiplex simulate`` and ``linbtf multiplex demux`` call; the
numerics are :mod:`linbtf.acquisition.multiplex`'s (S-matrices, the camera
model, demultiplexing, denoising), the files :mod:`linbtf.io.captures`'.

- :func:`simulate_captures`: every view of a BTF on a lights x views sampling
  captured under S-matrix patterns (or single lights) with a camera model, as
  a :class:`~linbtf.io.captures.Captures` that keeps the noise-free images;
- :func:`demultiplex_captures`: the single-light images of the captures
  (den Brok et al. 2015, eq. 4.2), denoised by a basis where one is given,
  and their errors against the noise-free images where the captures keep them
  (:func:`linbtf.workflows.comparison.linear_errors`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..btf import Btf
from ..errors import ArgumentError, ColorError, SamplingError, ShapeError
from ..io.captures import CHANNEL_COLOR_MODELS, Captures, Demultiplexed
from .layout import layout_meta

__all__ = ["pattern_summary", "simulate_captures", "demultiplex_captures", "linear_matrix", "DemuxResult"]


def linear_matrix(btf: Btf, channel: str) -> np.ndarray:
    """The (n, m) linear radiance of one channel of a BTF: ``Y`` (of ``yuv``), ``R``, ``G`` or ``B``."""
    if channel not in CHANNEL_COLOR_MODELS:
        raise ArgumentError(f"channel must be one of {sorted(CHANNEL_COLOR_MODELS)} (linear radiance), got {channel!r}")
    return btf.to_color_model(CHANNEL_COLOR_MODELS[channel]).matrix(channel)


def pattern_summary(lights: int, *, remainder: str = "blocks") -> dict:
    """What the patterns of :func:`linbtf.acquisition.multiplex.pattern_matrix` for ``lights`` lights are.

    Returns
    -------
    dict
        ``lights``, ``best_order`` (the largest S-matrix order), ``blocks`` (the block orders, 1 for a light
        captured alone), ``construction`` and ``predicted_gain_per_block`` (each distinct order, descending:
        its Hadamard family and the gain (n + 1) / (2 sqrt(n)) under signal-independent noise).
    """
    from ..acquisition import multiplex as mx

    best = mx.best_order(lights)
    blocks = mx.block_orders(lights) if remainder == "blocks" else [best] + [1] * (lights - best)
    orders = sorted(set(blocks), reverse=True)
    return {
        "lights": lights,
        "best_order": best,
        "blocks": blocks,
        "construction": [(mx.constructions(b) or ("-",))[0] for b in orders],
        "predicted_gain_per_block": {str(b): mx.predicted_gain(b) for b in orders},
    }


def simulate_captures(
    btf: Btf,
    *,
    channel: str = "Y",
    single: bool = False,
    camera=None,
    scale: float = 1.0,
    rng=0,
    progress: bool = False,
) -> Captures:
    """Capture every view of ``btf`` under illumination patterns with a camera model.

    Parameters
    ----------
    btf : Btf
        On a lights x views sampling (``sampling.grid`` = (L, V)).
    channel : {"Y", "R", "G", "B"}
        The linear channel captured.
    single : bool
        Single lights (the identity) instead of the S-matrix patterns of
        :func:`linbtf.acquisition.multiplex.pattern_matrix`.
    camera : Camera, optional
        Default :class:`linbtf.acquisition.multiplex.Camera()`.
    scale : float
        Time factor of :func:`linbtf.acquisition.multiplex.capture_views`.
    rng : numpy.random.Generator or int
        Random state of the noise.
    progress : bool

    Returns
    -------
    Captures
        Captures (p, V, m), their variance, saturation and exposure, and the
        noise-free images (L, V, m) as ``truth``; ``meta["exposure_seconds"]`` the
        total exposure time, every averaged frame counted.

    Raises
    ------
    SamplingError
        A sampling without a lights x views grid.
    """
    from ..acquisition import multiplex as mx

    if btf.sampling.grid is None:
        raise SamplingError(f"{btf.name}: the sampling has no lights x views grid to multiplex over")
    lights, views = btf.sampling.grid
    B = linear_matrix(btf, channel)
    Bv = B.reshape(views, lights, btf.m)
    M = np.eye(lights, dtype=np.uint8) if single else mx.pattern_matrix(lights)
    cam = mx.Camera() if camera is None else camera
    captured, variance, saturated, exposure, total = mx.capture_views(
        cam, Bv, M=M, scale=scale, demux=False, rng=rng, progress=progress
    )
    # stored (patterns, views, m): one row per pattern, as demultiplex takes them
    return Captures(
        M,
        captured.transpose(1, 0, 2),
        saturated.transpose(1, 0, 2),
        variance.transpose(1, 0, 2),
        exposure.T,
        btf.shape,
        channel,
        btf.sampling,
        truth=Bv.transpose(1, 0, 2),
        name=btf.name,
        meta={
            **layout_meta(btf.meta),  # masked photographs stay in their image through the capture
            "patterns": "single lights" if single else "S-matrix blocks",
            "exposure_seconds": float(total),
        },
    )


@dataclass
class DemuxResult:
    """What :func:`demultiplex_captures` returns.

    Attributes
    ----------
    images : Demultiplexed
        The single-light images (denoised where a basis was given), as a file holds them.
    demultiplexed : ndarray, shape (n, m)
        The demultiplexed images before denoising.
    denoised : dict or None
        The denoising's ``method``, ``k`` and what :func:`~linbtf.acquisition.multiplex.denoise` reports.
    against_truth : dict
        ``{"demultiplexed": errors, "denoised": errors}`` (:func:`linbtf.workflows.comparison.linear_errors`)
        where the captures keep their noise-free images; else empty.
    """

    images: Demultiplexed
    demultiplexed: np.ndarray
    denoised: dict | None = None
    against_truth: dict = field(default_factory=dict)


def check_denoising_basis(basis, captures: Captures, *, label: str = "the basis") -> None:
    """Refuse a basis that cannot denoise the captures: another transform than linear, or another sampling size.

    Raises
    ------
    ColorError
        The basis codes a log or ratio channel (the captures are linear radiance).
    ShapeError
        Its rows are not the captures' L V images.
    """
    from ..acquisition.checks import transform_of

    channel = captures.channel
    if transform_of(basis.channel) != "linear":
        raise ColorError(
            f"{label} codes {basis.channel!r} ({transform_of(basis.channel)}, colour model "
            f"{basis.color_model!r}); the captures are linear radiance ({channel}): train the basis "
            f"on linear {channel} (colour model yuv or rgb)"
        )
    n = captures.lights * captures.views
    if basis.U.shape[0] != n:
        raise ShapeError(
            f"{label} has {basis.U.shape[0]} rows, the captures {n} (light x view) images: a basis of another sampling"
        )


def demultiplex_captures(
    captures: Captures,
    *,
    basis=None,
    denoise: str | None = None,
    block: int | None = None,
    on_saturated: str = "raise",
    basis_label: str = "the basis",
) -> DemuxResult:
    """The single-light images of multiplexed captures, denoised by a basis if one is given.

    Parameters
    ----------
    captures : Captures
    basis : Basis, optional
        On the captures' sampling, coding their linear channel.
    denoise : {"auto", "project", "shrink", "wiener"}, optional
        With ``basis``: the method of :func:`linbtf.acquisition.multiplex.denoise` (default ``"auto"``).
    block : int, optional
        ``"auto"``: texels per decision (default that function's).
    on_saturated : {"raise", "nan", "ignore"}
        Saturated captures: an error, NaN where they reach, or used as they are.
    basis_label : str
        How messages name the basis (e.g. its file).

    Returns
    -------
    DemuxResult

    Raises
    ------
    ArgumentError
        ``denoise`` without a basis, ``block`` with another method than auto, or NaN left by
        ``on_saturated="nan"`` where a basis should denoise.
    ColorError, ShapeError
        A basis that cannot denoise these captures (:func:`check_denoising_basis`).
    """
    from ..acquisition import multiplex as mx

    if denoise is not None and basis is None:
        raise ArgumentError("denoise needs a basis (the basis that denoises)")
    if block is not None and (denoise or "auto") != "auto":
        raise ArgumentError(f"block applies to denoise='auto' only, not {denoise!r}")
    if basis is not None:
        check_denoising_basis(basis, captures, label=basis_label)
    M = captures.patterns
    X = mx.demultiplex(M, captures.captured, saturated=captures.saturated, on_saturated=on_saturated)
    lights, views, m = X.shape

    def rows(A):  # (lights, views, m) -> (n, m), row = light + lights * view
        return A.transpose(1, 0, 2).reshape(views * lights, m)

    demuxed = D = rows(X)
    result = DemuxResult(images=None, demultiplexed=demuxed)  # images set below
    if basis is not None:
        if on_saturated == "nan" and np.isnan(D).any():
            raise ArgumentError(
                "saturated values were set to NaN; denoising needs on-saturated 'ignore' or no saturated values"
            )
        V = rows(mx.demultiplexed_variance(M, captures.variance))
        method = denoise or "auto"
        options = {"block": block} if block is not None else {}
        D, info = mx.denoise(
            basis, D, method=method, noise_var=V, channel=captures.channel, return_info=True, **options
        )
        result.denoised = {
            "k": basis.k,
            "method": method,
            **{k: v for k, v in info.items() if k not in ("method", "k")},
        }
    if captures.truth is not None:
        from .comparison import linear_errors

        T = rows(np.asarray(captures.truth, dtype=np.float64))
        result.against_truth["demultiplexed"] = linear_errors(T, demuxed)
        if basis is not None:
            result.against_truth["denoised"] = linear_errors(T, D)
    meta = {**layout_meta(captures.meta), "demultiplexed_from": captures.name}
    if result.denoised is not None:
        meta["denoised"] = {k: v for k, v in result.denoised.items() if not isinstance(v, np.ndarray)}
    result.images = Demultiplexed(D, captures.shape, captures.channel, captures.sampling, name=captures.name, meta=meta)
    return result
