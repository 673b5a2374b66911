"""A model or BTF with the ``linbtf`` BSDF's options, evaluated in NumPy: the plugin's reference.

:class:`Material` holds what the Mitsuba plugin renders (a
:class:`~linbtf.model.LinearModel` or raw :class:`~linbtf.btf.Btf`, its
rank, tiling, cosine convention, direction method, texel filter and
sampler) and computes ``eval``, ``pdf`` and ``sample`` in NumPy with
:func:`linbtf.render.evaluate`, the evaluation the viewer and ``linbtf
export`` share. The plugin itself runs the Dr.Jit kernel of
:mod:`linbtf.render.kernel` on tables built from the same material; the tests
hold the two to float32 agreement. The conventions (geometry, the light
cosine, the lobe sampler) are documented in :mod:`linbtf.render.mitsuba`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..btf import Btf, cosine_in_data
from ..errors import LinbtfError, RankError
from ..model import LinearModel
from .directions import pair_interpolator
from .evaluate import METHODS, evaluate, evaluate_rows, smooth_interpolator
from .importance import DEFAULT_MIX, LobeSampler
from .kernel import FILTERS

__all__ = ["COSINE_OPTIONS", "FILTERS", "SAMPLERS", "Material", "RenderError", "boolean_option", "load_material"]

#: Values of the ``cosine`` option.
COSINE_OPTIONS = ("auto", "included", "excluded")
#: Values of the ``sampler`` option: cosine-weighted, or a mixture with the model's mean-ABRDF lobes.
SAMPLERS = ("lobes", "cosine")


class RenderError(LinbtfError, ValueError):
    """A render that cannot be set up: Mitsuba missing, a bad variant, scene or plugin option."""


def boolean_option(name: str, value) -> bool:
    """``value`` of a boolean plugin option as a bool; anything else (a string "yes" among them) is refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise RenderError(f"{name} must be True or False, got {value!r}")
    return bool(value)


class Material:
    """A model or BTF with the plugin's options; ``eval``, ``pdf`` and ``sample`` in NumPy (the reference).

    Parameters
    ----------
    source : LinearModel or Btf
    rank : int, optional
        Components of a model to use: each channel at ``min(rank, its own)``
        (default: each channel's own, e.g. all of a 21/1/1 model).
    scale : float
        Texture tiling: the texel under ``(u, v)`` is that of ``frac((u, v) * scale)``.
    cosine : {"auto", "included", "excluded"}
        Whether the data includes the light's cosine; ``auto`` reads
        ``meta["cosine_in_data"]`` (absent: included).
    method : {"interpolate", "nearest", "smooth"}
        Direction interpolation of :func:`linbtf.render.evaluate` (``smooth``: the continuous
        angular model of :mod:`linbtf.render.angular`).
    sampler : {"lobes", "cosine"}
        Importance sampling: the mixture with the model's mean-ABRDF lobes, or cosine-weighted alone.
    mix : float
        Share of cosine-weighted samples in the ``lobes`` mixture, in (0, 1].
    filter : {"bilinear", "nearest", "mipmap"}
        Texel filter of the plugin's kernel (:mod:`linbtf.render.kernel`). The NumPy
        :meth:`eval` here is the ``nearest`` texel's (the reference the kernel is tested against).
    stochastic : bool
        The plugin's kernel reads one direction row and one texel tap per query, drawn by their
        weights (stochastic filtering, :class:`~linbtf.render.kernel.Kernel`): faster, noisier
        per sample, the same image in expectation (for the log colour model, decoded values
        blended). The NumPy :meth:`eval` is deterministic either way.
    """

    def __init__(
        self,
        source,
        *,
        rank: int | None = None,
        scale: float = 1.0,
        cosine: str = "auto",
        method: str = "interpolate",
        sampler: str = "lobes",
        mix: float = DEFAULT_MIX,
        filter: str = "bilinear",
        stochastic: bool = False,
    ):
        if not isinstance(source, (LinearModel, Btf)):
            raise RenderError(f"the linbtf BSDF needs a LinearModel or a Btf, got {type(source).__name__}")
        if cosine not in COSINE_OPTIONS:
            raise RenderError(f"cosine must be one of {COSINE_OPTIONS}, got {cosine!r}")
        if method not in METHODS:
            raise RenderError(f"method must be one of {METHODS}, got {method!r}")
        if sampler not in SAMPLERS:
            raise RenderError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
        if filter not in FILTERS:
            raise RenderError(f"filter must be one of {FILTERS}, got {filter!r}")
        self.filter = filter
        self.stochastic = boolean_option("stochastic", stochastic)
        mix = float(mix)
        if not 0 < mix <= 1:
            raise RenderError(f"mix (the share of cosine-weighted samples) must lie in (0, 1], got {mix!r}")
        scale = float(scale)
        if not np.isfinite(scale) or scale <= 0:
            raise RenderError(f"scale must be a positive number, got {scale!r}")
        if rank is not None:
            if not isinstance(source, LinearModel):
                raise RenderError("rank applies to a model, not to a raw BTF")
            if isinstance(rank, (list, tuple, np.ndarray, dict)):
                raise RenderError(f"rank takes one integer (each channel at min(rank, its own)), got {rank!r}")
            try:
                source.channel_ranks(rank)  # each channel at min(rank, its own)
            except RankError as exc:
                raise RenderError(str(exc)) from None
            rank = int(rank)
        self.source, self.rank, self.scale, self.method = source, rank, scale, method
        if cosine == "auto":
            cosine = "included" if cosine_in_data(source.meta) else "excluded"
        self.cosine_included = cosine == "included"
        # Geometric interpolation of the cosine where the channels are log luminance (see the module notes).
        self._log_cosine = source.color_model == "ubo2014"
        self._light_cos = np.clip(source.sampling.light[:, 2], 1e-6, None)
        self.sampler, self.mix = sampler, mix
        self.lobes = LobeSampler(source, rank=rank) if sampler == "lobes" else None

    def _mix(self, view) -> np.ndarray:
        """Share of cosine samples per query: 1 where the nearest view has no light triangles."""
        if self.lobes is None:
            return np.ones(len(view))
        has = np.array([c.size > 0 for c in self.lobes.cdf])[self.lobes.nearest_view(view)]
        return np.where(has, self.mix, 1.0)

    def pdf(self, view, light) -> np.ndarray:
        """Density in solid angle of :meth:`sample`'s light given the view (both (q, 3), z > 0), shape (q,)."""
        cos = np.clip(light[:, 2], 0.0, None) / np.pi
        if self.lobes is None:
            return cos
        mix = self._mix(view)
        return mix * cos + (1 - mix) * self.lobes.pdf(view, light)

    def sample(self, view, u1, u2) -> tuple[np.ndarray, np.ndarray]:
        """Draw a light per view: cosine-weighted with probability ``mix``, else from the lobes.

        Parameters
        ----------
        view : ndarray, shape (q, 3)
        u1 : ndarray, shape (q,)
            Picks the strategy, then (rescaled) the lobe's triangle.
        u2 : ndarray, shape (q, 2)

        Returns
        -------
        light : ndarray, shape (q, 3)
        pdf : ndarray, shape (q,)
            :meth:`pdf` at the drawn light (the one-sample mixture density).
        """
        r, phi = np.sqrt(u2[:, 0]), 2 * np.pi * u2[:, 1]
        light = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.clip(1 - u2[:, 0], 0, None))])
        mix = self._mix(view)
        lobe = u1 >= mix
        if lobe.any():
            u = np.column_stack([(u1[lobe] - mix[lobe]) / (1 - mix[lobe]), u2[lobe]])
            light[lobe] = self.lobes.sample(view[lobe], u)[0]
        return light, self.pdf(view, light)

    @property
    def shape(self) -> tuple[int, int]:
        return self.source.shape

    def texels(self, uv) -> np.ndarray:
        """Texel (column) index under texture coordinates ``uv`` (..., 2): nearest, wrapped."""
        h, w = self.source.shape
        t = np.asarray(uv, dtype=np.float64) * self.scale
        t -= np.floor(t)
        x = np.minimum((t[..., 0] * w).astype(np.int64), w - 1)
        y = np.minimum((t[..., 1] * h).astype(np.int64), h - 1)
        return x + w * y

    def eval(self, light, view, uv, cos_out) -> np.ndarray:
        """``f(light, view) * cos_out`` as linear RGB.

        Parameters
        ----------
        light, view : ndarray, shape (q, 3)
            Unit directions in the sample frame, z > 0.
        uv : ndarray, shape (q, 2)
        cos_out : ndarray, shape (q,)
            Cosine of Mitsuba's outgoing direction ``wo`` (the light in
            radiance transport).

        Returns
        -------
        ndarray, shape (q, 3), float64
        """
        if self.method == "smooth":
            return self._eval_smooth(light, view, uv, cos_out)
        interp = pair_interpolator(self.source.sampling)
        if self.method == "nearest":
            rows = interp.nearest(light, view)[:, None]
            w = np.ones(rows.shape)
        else:
            rows, w = interp.weights(light, view)
        rgb = evaluate_rows(self.source, rows, w, self.texels(uv), rank=self.rank)
        if not self.cosine_included:
            return rgb * cos_out[:, None]
        # The light cosine of the measured rows, interpolated with the data's own weights.
        lc = self._light_cos[rows]
        c = np.exp(np.einsum("qa,qa->q", w, np.log(lc))) if self._log_cosine else np.einsum("qa,qa->q", w, lc)
        return rgb * (cos_out / c)[:, None]

    def _eval_smooth(self, light, view, uv, cos_out) -> np.ndarray:
        """:meth:`eval` with the continuous angular model (:mod:`linbtf.render.angular`).

        The light cosine of the measured rows goes through the same smoother (in log where the channels are
        log luminance), so that dividing it out stays consistent with the data it was measured in.
        """
        rgb = evaluate(self.source, light, view, self.texels(uv), rank=self.rank, method="smooth")
        if not self.cosine_included:
            return rgb * cos_out[:, None]
        f = np.log(self._light_cos) if self._log_cosine else self._light_cos
        c = smooth_interpolator(self.source).apply(f[:, None], light, view)[:, 0]
        c = np.exp(c) if self._log_cosine else np.clip(c, 1e-6, None)
        return rgb * (cos_out / c)[:, None]


def load_material(path, *, rank: int | None = None, **options) -> Material:
    """A :class:`Material` from a file: a linbtf ``.npz``/Zarr model or BTF, or a UBO ``.btf``.

    A DFMF ``.btf`` is read as its factors (never decompressed); a raw FMF
    ``.btf`` is expanded (at most :data:`linbtf.io.files.DEFAULT_MAX_BYTES`).

    Parameters
    ----------
    path : path-like
    rank : int, optional
        As :class:`Material` (a DFMF file forms only that many components).
    **options
        ``scale``, ``cosine``, ``method``, ``sampler``, ``mix``, ``filter``,
        ``stochastic``: as :class:`Material`, with its defaults.

    Raises
    ------
    RenderError, FormatError
        A file that holds a basis, or nothing linbtf reads.
    """
    from .. import io
    from ..basis import Basis

    path = Path(path)
    if io.detect(path) == "btf" and io.open_btf(path).kind == "dfmf":
        # Only the leading RANK triplets are formed (n x RANK products, not n x k).
        source = io.open_btf(path).to_model(rank=rank)
    else:
        source = io.read(path)
    if isinstance(source, Basis):
        raise RenderError(f"{path}: holds a basis without per-texel weights; render a fitted model or a BTF")
    return Material(source, rank=rank, **options)
