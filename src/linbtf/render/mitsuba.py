"""A linbtf model as a Mitsuba 3 BSDF: the ``linbtf`` plugin.

:func:`register` (or :func:`import_mitsuba`) registers a BSDF named
``linbtf`` with Mitsuba 3 (``pip install 'linbtf[mitsuba]'``, ``mitsuba==3.9.1``).
It evaluates a :class:`~linbtf.model.LinearModel` straight from its factors
(or a raw :class:`~linbtf.btf.Btf`) with :func:`linbtf.render.evaluate`, the
one direction interpolation and colour decoding that the browser viewer and
``linbtf export`` use too, at the local directions of each shading point and
the texel under its texture coordinates.

Geometry
--------
The BTF's sample frame is Mitsuba's shading frame: x = ``sh_frame.s`` (along
dp/du), y = ``sh_frame.t`` (= n x s), z = the shading normal. The texel is
the nearest one to ``(u, v) * scale`` wrapped to [0, 1): column
``floor(frac(u * scale) * w)``, row ``floor(frac(v * scale) * h)`` (row 0 at
v = 0, as Mitsuba's ``bitmap`` texture). In radiance transport the view is
``si.wi`` (towards the camera) and the light is ``wo``; in importance
transport the two swap. The BSDF is one-sided: zero when either direction is
below the surface.

BTF values and the BSDF
-----------------------
Mitsuba's ``BSDF.eval`` returns ``f(wi, wo) * cos(theta_o)``. A measured BTF
value is the reflected radiance for a light of unit irradiance at normal
incidence, which includes the foreshortening ``cos(theta_l)`` of the light:
``B = f * cos(theta_l)``. Which convention a file has:

==========================  ====================================  ==================
source                      convention                            ``meta`` key
==========================  ====================================  ==================
``linbtf.synth``            cosine included                       ``cosine_in_data``
UBO2014 ``.btf`` (v > 1)    its header's cosine flag              ``cosine_in_data``
UBO ``.btf`` v 1            no flag: read as excluded (the        ``cosine_in_data``
                            reader's convention)
psm, RTI and other          cosine included (photographs of a     (absent)
photographs, image sets     lit sample always include it)
==========================  ====================================  ==================

An absent key means "included" (measured data); the plugin's ``cosine``
option overrides it. With the cosine excluded the data is the ABRDF ``f`` and
the plugin returns ``B * cos(theta_o)``. With it included the plugin returns
``B * cos(theta_o) / c~``, where ``c~`` is the light cosine of the measured
rows interpolated with the same weights as the data (linear for linear
channels, geometric for the log-luminance model, so that the data of a
Lambertian surface, ``rho / pi * cos(theta_l)``, gives exactly
``rho / pi * cos(theta_o)`` everywhere): at a measured pair the factor is
exactly 1, between measured lights it corrects the interpolation's cosine to
the query's, and beyond the lowest measured ring (where the interpolation
holds the boundary value) it makes the foreshortening fall to 0 at the
horizon instead of holding ``cos(75 deg)``.

Sampling
--------
``sampler="lobes"`` (default): a one-sample mixture (Veach 1997, 9.2) of
cosine-weighted hemisphere sampling (share ``mix`` = 0.3) and
:class:`~linbtf.render.importance.LobeSampler`, which draws the light from
the model's texel-averaged ABRDF at the measured view nearest to ``wi``
(a Delaunay triangle of that view's lights by its mean value times solid
angle, then a uniform point in it); the pdf is the mixture's density, exact
by construction. ``sampler="cosine"``: cosine-weighted alone (pdf
``cos(theta_o) / pi``). In importance transport (light tracing) both use
cosine-weighted sampling. The cosine share covers the directions below the
dome's lowest ring, where the lobes have no density.

Variants and speed
------------------
RGB variants only (``scalar_rgb``, ``llvm_ad_rgb``, ``cuda_ad_rgb``): the
model decodes to linear RGB. ``eval`` converts the wavefront to NumPy, so the
JIT variants must trace loops and virtual calls in evaluated (wavefront)
mode; :func:`register` turns Dr.Jit's ``SymbolicLoops`` and ``SymbolicCalls``
flags off for the process. The ``llvm_*`` variants crash with LLVM 14/15 in
Dr.Jit's JIT and work with LLVM 19; :func:`import_mitsuba` points
``DRJIT_LIBLLVM_PATH`` at Debian's ``libLLVM.so.19.1`` when it exists and the
variable is unset (``apt-get install libllvm19``).

Use in one's own scene
----------------------
Python::

    from linbtf.render import mitsuba as lm
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")        # sets the variant, registers "linbtf"
    scene = mi.load_dict({"type": "scene", ...,
        "shape": {"type": "sphere", "bsdf": {"type": "linbtf", "filename": "wood.npz",
                                              "scale": 2.0, "rank": 32}}})

or, with a model in memory, ``"bsdf": lm.bsdf_dict(model, scale=2.0)``. XML
(after :func:`register` in the same process)::

    <bsdf type="linbtf">
        <string name="filename" value="wood.npz"/>
        <float name="scale" value="2"/>
        <integer name="rank" value="32"/>
        <string name="cosine" value="auto"/>   <!-- auto | included | excluded -->
        <string name="sampler" value="lobes"/> <!-- lobes | cosine -->
    </bsdf>

References
----------
.. [1] W. Jakob, S. Speierer, N. Roussel et al., "Mitsuba 3 renderer",
   https://mitsuba-renderer.org, version 3.9.1 (Python plugins:
   ``mi.register_bsdf``).
.. [2] D. den Brok, M. Weinmann, R. Klein, "Linear models for material BTFs
   and possible applications", 2015, section 2 (the BTF as ABRDFs).
"""

from __future__ import annotations

import glob
import os
import threading
from pathlib import Path

import numpy as np

from ..btf import Btf, cosine_in_data
from ..errors import LinbtfError
from ..model import LinearModel
from .directions import pair_interpolator
from .evaluate import METHODS, evaluate, evaluate_rows, smooth_interpolator
from .importance import DEFAULT_MIX, LobeSampler

__all__ = ["RenderError", "MITSUBA_VERSION", "LLVM_CANDIDATES", "llvm_library", "import_mitsuba", "register",
           "load_material", "bsdf_dict", "Material", "COSINE_OPTIONS", "SAMPLERS", "RGB_VARIANTS"]

#: The Mitsuba release the plugin is written and tested against (``linbtf[mitsuba]``).
MITSUBA_VERSION = "3.9.1"
#: Where Debian and Ubuntu put LLVM 19's shared library (package ``libllvm19``).
LLVM_CANDIDATES = ("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1", "/usr/lib/aarch64-linux-gnu/libLLVM.so.19.1",
                   "/usr/lib/llvm-19/lib/libLLVM.so.19.1")
#: The variants the plugin renders in (the model decodes to linear RGB).
RGB_VARIANTS = ("scalar_rgb", "llvm_ad_rgb", "cuda_ad_rgb")
#: Values of the ``cosine`` option.
COSINE_OPTIONS = ("auto", "included", "excluded")
#: Values of the ``sampler`` option: cosine-weighted, or a mixture with the model's mean-ABRDF lobes.
SAMPLERS = ("lobes", "cosine")

_INSTALL_HINT = "pip install 'linbtf[mitsuba]'"


class RenderError(LinbtfError, ValueError):
    """A render that cannot be set up: Mitsuba missing, a bad variant, scene or plugin option."""


def llvm_library() -> str | None:
    """The LLVM library Dr.Jit's ``llvm_*`` variants should load, or None.

    ``DRJIT_LIBLLVM_PATH`` when set, else the first of :data:`LLVM_CANDIDATES`
    (or any ``libLLVM.so.19*`` beside them) that exists.
    """
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env:
        return env
    for path in LLVM_CANDIDATES:
        if os.path.exists(path):
            return path
    found = sorted(glob.glob("/usr/lib/*/libLLVM.so.19*") + glob.glob("/usr/lib/llvm-19/lib/libLLVM.so.19*"))
    return found[0] if found else None


_lock = threading.Lock()
_registered: set[str] = set()


def import_mitsuba(*, variant: str | None = None):
    """Import Mitsuba, set ``variant`` and register the ``linbtf`` BSDF for it.

    Sets ``DRJIT_LIBLLVM_PATH`` (when unset) to :func:`llvm_library` before
    Dr.Jit is first imported: the ``llvm_*`` variants need LLVM 19.

    Parameters
    ----------
    variant : str, optional
        One of :data:`RGB_VARIANTS`; default: the current variant if one is
        set, else ``llvm_ad_rgb`` where it works and ``scalar_rgb`` otherwise.

    Returns
    -------
    module
        ``mitsuba``, with the variant set.

    Raises
    ------
    RenderError
        Mitsuba is not installed, or the variant is not an RGB variant of
        this build.
    """
    lib = llvm_library()
    if lib and "DRJIT_LIBLLVM_PATH" not in os.environ:
        os.environ["DRJIT_LIBLLVM_PATH"] = lib
    try:
        import mitsuba as mi
    except ImportError:
        raise RenderError(f"rendering needs Mitsuba {MITSUBA_VERSION}: {_INSTALL_HINT}") from None
    if variant is None:
        variant = mi.variant() or ("llvm_ad_rgb" if lib else "scalar_rgb")
    if variant not in RGB_VARIANTS:
        raise RenderError(f"variant {variant!r} is not supported: the linbtf BSDF renders in {RGB_VARIANTS}")
    if variant not in mi.variants():
        raise RenderError(f"variant {variant!r} is not in this Mitsuba build (it has {mi.variants()})")
    try:
        mi.set_variant(variant)
    except Exception as exc:  # Dr.Jit reports a missing LLVM/CUDA backend as a plain exception
        raise RenderError(f"cannot start Mitsuba variant {variant!r}: {exc}") from None
    register(mi=mi)
    return mi


def register(*, mi=None) -> None:
    """Register the ``linbtf`` BSDF for Mitsuba's current variant (idempotent).

    In the JIT variants this also turns Dr.Jit's symbolic loops and calls off
    for the whole process: the plugin's ``eval`` runs NumPy on concrete
    wavefronts, which recorded (symbolic) loops cannot give it.
    """
    if mi is None:
        mi = import_mitsuba()  # it calls back into register
        return
    variant = mi.variant()
    if variant not in RGB_VARIANTS:
        raise RenderError(f"variant {variant!r} is not supported: the linbtf BSDF renders in {RGB_VARIANTS}")
    import drjit as dr

    if dr.is_jit_v(mi.Float):
        dr.set_flag(dr.JitFlag.SymbolicLoops, False)
        dr.set_flag(dr.JitFlag.SymbolicCalls, False)
    with _lock:
        if variant in _registered:
            return
        cls = _bsdf_class(mi, dr)
        mi.register_bsdf("linbtf", lambda props: cls(props))
        _registered.add(variant)


# -- the material: a model and its conventions, independent of Mitsuba ------------------------

class Material:
    """A model or BTF with the plugin's options: what ``eval`` computes, in NumPy.

    Parameters
    ----------
    source : LinearModel or Btf
    rank : int, optional
        Components of a model to use (default all).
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
    """

    def __init__(self, source, *, rank: int | None = None, scale: float = 1.0, cosine: str = "auto",
                 method: str = "interpolate", sampler: str = "lobes", mix: float = DEFAULT_MIX):
        if not isinstance(source, (LinearModel, Btf)):
            raise RenderError(f"the linbtf BSDF needs a LinearModel or a Btf, got {type(source).__name__}")
        if cosine not in COSINE_OPTIONS:
            raise RenderError(f"cosine must be one of {COSINE_OPTIONS}, got {cosine!r}")
        if method not in METHODS:
            raise RenderError(f"method must be one of {METHODS}, got {method!r}")
        if sampler not in SAMPLERS:
            raise RenderError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
        mix = float(mix)
        if not 0 < mix <= 1:
            raise RenderError(f"mix (the share of cosine-weighted samples) must lie in (0, 1], got {mix!r}")
        scale = float(scale)
        if not np.isfinite(scale) or scale <= 0:
            raise RenderError(f"scale must be a positive number, got {scale!r}")
        if rank is not None:
            k = min(cm.rank for cm in source.channels.values()) if isinstance(source, LinearModel) else None
            if k is None:
                raise RenderError("rank applies to a model, not to a raw BTF")
            if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 1 <= rank <= k:
                raise RenderError(f"rank must be an integer in [1, {k}] (the model's rank), got {rank!r}")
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


def load_material(path, *, rank: int | None = None, scale: float = 1.0, cosine: str = "auto",
                  method: str = "interpolate", sampler: str = "lobes") -> Material:
    """A :class:`Material` from a file: a linbtf ``.npz``/Zarr model or BTF, or a UBO ``.btf``.

    A DFMF ``.btf`` is read as its factors (never decompressed); a raw FMF
    ``.btf`` is expanded (at most :data:`linbtf.io.files.DEFAULT_MAX_BYTES`).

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
    return Material(source, rank=rank, scale=scale, cosine=cosine, method=method, sampler=sampler)


# In-memory materials for bsdf_dict: Mitsuba's Properties hold no Python objects, only their key.
_MATERIALS: dict[str, Material] = {}


def bsdf_dict(source, *, rank: int | None = None, scale: float = 1.0, cosine: str = "auto",
              method: str = "interpolate", sampler: str = "lobes") -> dict:
    """A ``mi.load_dict`` entry of a ``linbtf`` BSDF for a model in memory or a file.

    Parameters
    ----------
    source : LinearModel, Btf, Material or path-like
    rank, scale, cosine, method, sampler
        As :class:`Material` (ignored for a Material, which has its own).

    Returns
    -------
    dict
        ``{"type": "linbtf", ...}``; an in-memory source is held by this
        module under the key ``"material"`` for as long as the process runs.
    """
    if isinstance(source, (str, os.PathLike)):
        d = {"type": "linbtf", "filename": str(source), "scale": float(scale), "cosine": cosine, "method": method,
             "sampler": sampler}
        if rank is not None:
            d["rank"] = int(rank)
        return d
    mat = source if isinstance(source, Material) else Material(source, rank=rank, scale=scale, cosine=cosine,
                                                                method=method, sampler=sampler)
    key = f"mem:{id(mat):x}"
    _MATERIALS[key] = mat
    return {"type": "linbtf", "material": key}


def _material_from_props(props) -> Material:
    def get(name, default):
        return props[name] if name in props else default

    if "material" in props:
        key = props["material"]
        if key not in _MATERIALS:
            raise RenderError(f"linbtf BSDF: no in-memory material {key!r} (made by bsdf_dict in this process)")
        return _MATERIALS[key]
    if "filename" not in props:
        raise RenderError("linbtf BSDF: give 'filename' (a model or .btf file) or 'material' (from bsdf_dict)")
    rank = get("rank", None)
    return load_material(props["filename"], rank=None if rank is None else int(rank), scale=float(get("scale", 1.0)),
                         cosine=str(get("cosine", "auto")), method=str(get("method", "interpolate")),
                         sampler=str(get("sampler", "lobes")))


def _bsdf_class(mi, dr):
    """The BSDF class of Mitsuba's current variant (Python plugins subclass the variant's ``mi.BSDF``)."""
    jit = dr.is_jit_v(mi.Float)
    flags = (mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
             | mi.BSDFFlags.SpatiallyVarying)

    def to_np(x, dim, n):
        # (dim, n) float64; a Dr.Jit array of width 1 (a literal) broadcasts over the wavefront.
        a = np.asarray(x, dtype=np.float64).reshape(dim, -1)
        return np.broadcast_to(a, (dim, n))

    class LinbtfBSDF(mi.BSDF):
        """Mitsuba BSDF ``linbtf``: see :mod:`linbtf.render.mitsuba`."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.material = _material_from_props(props)
            self.m_flags = flags
            self.m_components = [flags]

        def _eval(self, ctx, si, wo, active):
            if jit and dr.flag(dr.JitFlag.SymbolicScope):
                raise RenderError("the linbtf BSDF cannot be traced symbolically; call "
                                  "linbtf.render.mitsuba.register() before rendering")
            n = dr.width(wo) if jit else 1
            n = max(n, dr.width(si.wi), dr.width(si.uv)) if jit else 1
            wi_np, wo_np = to_np(si.wi, 3, n).T, to_np(wo, 3, n).T  # (q, 3)
            uv = to_np(si.uv, 2, n).T
            mask = (wi_np[:, 2] > 0) & (wo_np[:, 2] > 0)
            act = np.broadcast_to(np.asarray(active, dtype=bool).reshape(-1), (len(mask),)) if jit else bool(active)
            mask &= act
            out = np.zeros((len(mask), 3))
            enabled = ctx.is_enabled(mi.BSDFFlags.DiffuseReflection) or ctx.is_enabled(mi.BSDFFlags.GlossyReflection)
            if mask.any() and enabled:
                i, o = wi_np[mask], wo_np[mask]
                importance = ctx.mode == mi.TransportMode.Importance
                light, view = (i, o) if importance else (o, i)
                out[mask] = self.material.eval(light, view, uv[mask], o[:, 2])
            if jit:
                return mi.Color3f(out.T.astype(np.float32))
            return mi.Color3f(*out[0])

        def eval(self, ctx, si, wo, active=True):
            return self._eval(ctx, si, wo, active)

        def _lobes(self, ctx):
            # The lobe table samples lights given a view: radiance transport; importance uses cosines.
            return self.material.lobes is not None and ctx.mode == mi.TransportMode.Radiance

        def _np_pdf(self, si, wo, n):
            wi_np, wo_np = to_np(si.wi, 3, n).T, to_np(wo, 3, n).T
            ok = (wi_np[:, 2] > 0) & (wo_np[:, 2] > 0)
            out = np.zeros(n)
            if ok.any():
                out[ok] = self.material.pdf(wi_np[ok], wo_np[ok])
            return out

        def pdf(self, ctx, si, wo, active=True):
            ok = (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            if not self._lobes(ctx):
                return dr.select(ok & active, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)
            n = max(dr.width(wo), dr.width(si.wi)) if jit else 1
            p = self._np_pdf(si, wo, n)
            return dr.select(ok & active, mi.Float(p.astype(np.float32)) if jit else float(p[0]), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            if self._lobes(ctx):
                n = max(dr.width(sample1), dr.width(sample2), dr.width(si.wi)) if jit else 1
                wi_np = to_np(si.wi, 3, n).T
                u1, u2 = to_np(sample1, 1, n)[0], to_np(sample2, 2, n).T
                good = wi_np[:, 2] > 0
                wo_np, pdf_np = np.tile([0.0, 0.0, 1.0], (n, 1)), np.zeros(n)
                if good.any():
                    wo_np[good], pdf_np[good] = self.material.sample(wi_np[good], u1[good], u2[good])
                if jit:
                    wo, pdf = mi.Vector3f(wo_np.T.astype(np.float32)), mi.Float(pdf_np.astype(np.float32))
                else:
                    wo, pdf = mi.Vector3f(*wo_np[0]), float(pdf_np[0])
            else:
                wo = mi.warp.square_to_cosine_hemisphere(sample2)
                pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0) & (pdf > 0)
            bs.wo = wo
            bs.pdf = dr.select(ok, pdf, 0.0)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection if self._lobes(ctx)
                                        else +mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = 0
            value = self._eval(ctx, si, wo, ok)
            return bs, dr.select(ok, value / dr.select(ok, pdf, 1.0), 0.0)

        def traverse(self, callback):
            pass

        def parameters_changed(self, keys):
            pass

        def to_string(self):
            m = self.material
            return (f"LinbtfBSDF[source={m.source.name!r}, shape={m.shape}, rank={m.rank}, scale={m.scale}, "
                    f"cosine={'included' if m.cosine_included else 'excluded'}, method={m.method!r}, "
                    f"sampler={m.sampler!r}]")

    return LinbtfBSDF
