"""A linbtf model as a Mitsuba 3 BSDF: the ``linbtf`` plugin.

:func:`register` (or :func:`import_mitsuba`) registers a BSDF named
``linbtf`` with Mitsuba 3 (``pip install 'linbtf[mitsuba]'``, ``mitsuba==3.9.1``).
It evaluates a :class:`~linbtf.model.LinearModel` straight from its factors
(or a raw :class:`~linbtf.btf.Btf`) as Dr.Jit code that computes what
:func:`linbtf.render.evaluate` computes (the one direction interpolation and
colour decoding that the browser viewer and ``linbtf export`` use too), at
the local directions of each shading point and the texels under its texture
coordinates; :class:`~linbtf.render.material.Material` is the same in NumPy.

Geometry
--------
The BTF's sample frame is Mitsuba's shading frame: x = ``sh_frame.s`` (along
dp/du), y = ``sh_frame.t`` (= n x s), z = the shading normal. The texture
coordinate is ``(u, v) * scale`` wrapped to [0, 1); with ``filter="nearest"``
the texel is column ``floor(frac(u * scale) * w)``, row
``floor(frac(v * scale) * h)`` (row 0 at v = 0, as Mitsuba's ``bitmap``
texture); see "Texel filtering" for the others. In radiance transport the view is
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
model decodes to linear RGB. ``eval``, ``pdf`` and ``sample`` are Dr.Jit code
(:mod:`linbtf.render.kernel`) over flat tables built once per material
(:mod:`linbtf.render.tables`): grid point location instead of a search over
the measured directions, the coefficient planes gathered four at a time, the
colour model decoded in the kernel. Nothing leaves the JIT, so Mitsuba's
symbolic loops and calls stay on (:func:`register` changes no Dr.Jit flag)
and the same code traces for the ``llvm_*`` and ``cuda_*`` backends. The
``llvm_*`` variants crash with LLVM 14/15 in Dr.Jit's JIT and work with
LLVM 19; :func:`import_mitsuba` points ``DRJIT_LIBLLVM_PATH`` at Debian's
``libLLVM.so.19.1`` when it exists and the variable is unset (``apt-get
install libllvm19``). ``scalar_rgb`` runs the same kernel one query at a
time in Python: correct, and about a thousand times slower.

Texel filtering
---------------
``filter="bilinear"`` (default) blends the four texels around ``(u, v) *
scale`` (texel centres at half-integers, wrapped: the tiling has no seam);
``"nearest"`` takes the texel ``floor(frac(u * scale) * w)`` (the NumPy
evaluation's); ``"mipmap"`` blends bilinear lookups of two mip levels of the
coefficient planes (2 x 2 box averages: a linear model prefilters exactly)
at the level ``log2`` of the pixel's texel footprint, from Mitsuba's
``si.duv_dx``/``si.duv_dy`` (level 0 where the integrator gives no ray
differentials). Filtering blends values in the fitted channel space, before
decoding (for log luminance a geometric mean). ``stochastic=True`` reads one
of the direction rows and one of the texel taps of a query, drawn by their
weights (stochastic filtering, :class:`~linbtf.render.kernel.Kernel`): the
same image in expectation, a fraction of the coefficient reads.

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
        <string name="method" value="interpolate"/> <!-- interpolate | nearest | smooth -->
        <string name="filter" value="bilinear"/> <!-- nearest | bilinear | mipmap -->
        <boolean name="stochastic" value="false"/> <!-- one row and one texel per query -->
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
from typing import Any

from .kernel import FILTERS, Kernel
from .material import COSINE_OPTIONS, SAMPLERS, Material, RenderError, boolean_option, load_material
from .tables import KernelTables

__all__ = [
    "RenderError",
    "MITSUBA_VERSION",
    "LLVM_CANDIDATES",
    "llvm_library",
    "import_mitsuba",
    "register",
    "load_material",
    "bsdf_dict",
    "Material",
    "COSINE_OPTIONS",
    "SAMPLERS",
    "FILTERS",
    "RGB_VARIANTS",
    "kernel_of",
]

#: The Mitsuba release the plugin is written and tested against (``linbtf[mitsuba]``).
MITSUBA_VERSION = "3.9.1"
#: Where Debian and Ubuntu put LLVM 19's shared library (package ``libllvm19``).
LLVM_CANDIDATES = (
    "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1",
    "/usr/lib/aarch64-linux-gnu/libLLVM.so.19.1",
    "/usr/lib/llvm-19/lib/libLLVM.so.19.1",
)
#: The variants the plugin renders in (the model decodes to linear RGB).
RGB_VARIANTS = ("scalar_rgb", "llvm_ad_rgb", "cuda_ad_rgb")

_INSTALL_HINT = "pip install 'linbtf[mitsuba]'"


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

    Changes no Dr.Jit flag: the plugin is Dr.Jit code and traces inside
    Mitsuba's symbolic loops and calls.
    """
    if mi is None:
        mi = import_mitsuba()  # it calls back into register
        return
    variant = mi.variant()
    if variant not in RGB_VARIANTS:
        raise RenderError(f"variant {variant!r} is not supported: the linbtf BSDF renders in {RGB_VARIANTS}")
    import drjit as dr

    with _lock:
        if variant in _registered:
            return
        cls = _bsdf_class(mi, dr)
        mi.register_bsdf("linbtf", lambda props: cls(props))
        _registered.add(variant)


def kernel_of(mi, material: Material) -> Kernel:
    """The Dr.Jit :class:`~linbtf.render.kernel.Kernel` of a material in Mitsuba's current variant."""
    tables = KernelTables(
        material.source, rank=material.rank, method=material.method, cosine_included=material.cosine_included
    )
    return Kernel(
        mi,
        tables,
        scale=material.scale,
        filter=material.filter,
        lobes=material.lobes,
        mix=material.mix,
        stochastic=material.stochastic,
    )


# In-memory materials for bsdf_dict: Mitsuba's Properties hold no Python objects, only their key.
_MATERIALS: dict[str, Material] = {}


def bsdf_dict(
    source,
    *,
    rank: int | None = None,
    scale: float = 1.0,
    cosine: str = "auto",
    method: str = "interpolate",
    sampler: str = "lobes",
    filter: str = "bilinear",
    stochastic: bool = False,
) -> dict:
    """A ``mi.load_dict`` entry of a ``linbtf`` BSDF for a model in memory or a file.

    Parameters
    ----------
    source : LinearModel, Btf, Material or path-like
    rank, scale, cosine, method, sampler, filter, stochastic
        As :class:`Material` (ignored for a Material, which has its own).

    Returns
    -------
    dict
        ``{"type": "linbtf", ...}``; an in-memory source is held by this
        module under the key ``"material"`` for as long as the process runs.
    """
    options: dict[str, Any] = {"cosine": cosine, "method": method, "sampler": sampler, "filter": filter}
    if isinstance(source, (str, os.PathLike)):
        # Mitsuba's properties: the number and the boolean as their types (the plugin reads them back).
        d = {"type": "linbtf", "filename": str(source), "scale": float(scale), **options}
        d["stochastic"] = boolean_option("stochastic", stochastic)
        if rank is not None:
            d["rank"] = int(rank)
        return d
    mat = (
        source
        if isinstance(source, Material)
        else Material(source, rank=rank, scale=scale, stochastic=stochastic, **options)
    )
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
    return load_material(
        props["filename"],
        rank=None if rank is None else int(rank),
        scale=float(get("scale", 1.0)),
        cosine=str(get("cosine", "auto")),
        method=str(get("method", "interpolate")),
        sampler=str(get("sampler", "lobes")),
        filter=str(get("filter", "bilinear")),
        stochastic=get("stochastic", False),  # Material refuses anything but a boolean
    )


def _bsdf_class(mi, dr):
    """The BSDF class of Mitsuba's current variant (Python plugins subclass the variant's ``mi.BSDF``)."""
    jit = dr.is_jit_v(mi.Float)
    flags = (
        mi.BSDFFlags.DiffuseReflection
        | mi.BSDFFlags.GlossyReflection
        | mi.BSDFFlags.FrontSide
        | mi.BSDFFlags.SpatiallyVarying
    )

    def both(a, b):
        return a & b if jit else bool(a) and bool(b)

    class LinbtfBSDF(mi.BSDF):
        """Mitsuba BSDF ``linbtf``: see :mod:`linbtf.render.mitsuba`."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.material = _material_from_props(props)
            self.kernel = kernel_of(mi, self.material)
            self.pixel_angle = float(props["pixel_angle"]) if "pixel_angle" in props else 0.0
            self.pixel_size = float(props["pixel_size"]) if "pixel_size" in props else 0.0
            self.m_flags = flags
            self.m_components = [flags]

        def _level(self, si):
            """Mip level: log2 of the pixel's footprint in texels (``mipmap`` filter), else None.

            From the ray differentials where the integrator gives them (``si.duv_dx``, ``si.duv_dy``), and
            from the camera's ``pixel_size + distance * pixel_angle`` (set by linbtf.render.scenes) over
            ``|dp/du|``, ``|dp/dv|``, stretched by 1 / cos of the view: the larger of the two.
            """
            if self.material.filter != "mipmap":
                return None
            h, w = self.material.shape
            s = self.material.scale
            fx = dr.maximum(dr.abs(si.duv_dx.x) * w, dr.abs(si.duv_dx.y) * h) * s
            fy = dr.maximum(dr.abs(si.duv_dy.x) * w, dr.abs(si.duv_dy.y) * h) * s
            f = dr.maximum(fx, fy)
            if self.pixel_angle > 0 or self.pixel_size > 0:
                world = (self.pixel_size + si.t * self.pixel_angle) / dr.maximum(
                    dr.abs(mi.Frame3f.cos_theta(si.wi)), 0.1
                )
                fu = world / dr.maximum(dr.norm(si.dp_du), 1e-12) * w * s
                fv = world / dr.maximum(dr.norm(si.dp_dv), 1e-12) * h * s
                f = dr.maximum(f, dr.maximum(fu, fv))
            return dr.select(f > 1.0, dr.log2(dr.maximum(f, 1.0)), 0.0)

        def _eval(self, ctx, si, wo, active):
            enabled = ctx.is_enabled(mi.BSDFFlags.DiffuseReflection) or ctx.is_enabled(mi.BSDFFlags.GlossyReflection)
            ok = both(both(active, mi.Frame3f.cos_theta(si.wi) > 0), mi.Frame3f.cos_theta(wo) > 0)
            if not enabled:
                return dr.zeros(mi.Color3f)
            importance = ctx.mode == mi.TransportMode.Importance
            light, view = (si.wi, wo) if importance else (wo, si.wi)
            rgb = self.kernel.eval(light, view, si.uv, mi.Frame3f.cos_theta(wo), ok, level=self._level(si))
            return mi.Color3f(rgb[0], rgb[1], rgb[2])

        def eval(self, ctx, si, wo, active=True):
            return self._eval(ctx, si, wo, active)

        def _lobes(self, ctx):
            # The lobe table samples lights given a view: radiance transport; importance uses cosines.
            return self.kernel.lobes and ctx.mode == mi.TransportMode.Radiance

        def pdf(self, ctx, si, wo, active=True):
            ok = both(both(active, mi.Frame3f.cos_theta(si.wi) > 0), mi.Frame3f.cos_theta(wo) > 0)
            if not self._lobes(ctx):
                return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)
            return dr.select(ok, self.kernel.lobe_pdf(si.wi, wo, ok), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            good = both(active, mi.Frame3f.cos_theta(si.wi) > 0)
            if self._lobes(ctx):
                light, pdf = self.kernel.lobe_sample(si.wi, sample1, sample2, good)
                wo = mi.Vector3f(light[0], light[1], light[2])
            else:
                wo = mi.warp.square_to_cosine_hemisphere(sample2)
                pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            ok = both(both(good, mi.Frame3f.cos_theta(wo) > 0), pdf > 0)
            bs.wo = wo
            bs.pdf = dr.select(ok, pdf, 0.0)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(
                +mi.BSDFFlags.GlossyReflection if self._lobes(ctx) else +mi.BSDFFlags.DiffuseReflection
            )
            bs.sampled_component = 0
            value = self._eval(ctx, si, wo, ok)
            return bs, dr.select(ok, value / dr.select(ok, pdf, 1.0), 0.0)

        def traverse(self, callback):
            pass

        def parameters_changed(self, keys):
            pass

        def to_string(self):
            m = self.material
            return (
                f"LinbtfBSDF[source={m.source.name!r}, shape={m.shape}, rank={m.rank}, scale={m.scale}, "
                f"cosine={'included' if m.cosine_included else 'excluded'}, method={m.method!r}, "
                f"filter={m.filter!r}, stochastic={m.stochastic}, sampler={m.sampler!r}]"
            )

    return LinbtfBSDF
