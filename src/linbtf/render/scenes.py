"""Built-in Mitsuba scenes for a linbtf material, and rendering them to an image.

Every scene shares one frame: z points towards the camera, y up, x to the
right of the image; ``--light THETA,PHI`` is the direction *towards* the
light in that frame (degrees; theta from +z, phi from +x towards +y).

============  ====================================================================
scene         what
============  ====================================================================
``sphere``    a unit sphere (Mitsuba's ``sphere``: u = azimuth / 2 pi, v = polar
              angle / pi), perspective camera
``cloth``     a hanging curtain: a 2 x 2 sheet with folds that deepen downwards
              (a triangle mesh with u along x, v down the sheet)
``cylinder``  a vertical cylinder (Mitsuba's ``cylinder``: u = azimuth / 2 pi,
              v along the axis)
``patch``     the flat 2 x 2 sample (Mitsuba's ``rectangle``: u along x, v along
              y, normal +z = the sample frame), seen by an orthographic camera
              from ``view`` (theta, phi): every pixel sees the patch from one
              measured direction, as in the BTF's own measurement. From the
              normal the image is the texture upside down (row 0 at the
              bottom): x right and y up on a right-handed frame facing the camera
============  ====================================================================

Light: a directional light of unit irradiance (``light``), a lat-long
environment map (``envmap``, Mitsuba's ``envmap``: +y up) and a constant
environment (``ambient``), in any combination; at least one is required.

References
----------
.. [1] Mitsuba 3 plugin reference, "Shapes", "Emitters", "Sensors":
   https://mitsuba.readthedocs.io/en/v3.9.1/src/generated/plugins.html
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from .mitsuba import RenderError, bsdf_dict, import_mitsuba

__all__ = [
    "SCENES",
    "MAX_PASSES",
    "direction",
    "scene_dict",
    "render",
    "passes",
    "estimate_seconds",
    "write_image",
    "cloth_mesh",
]

#: The built-in scenes.
SCENES = ("sphere", "cloth", "cylinder", "patch")


def direction(theta_deg: float, phi_deg: float) -> np.ndarray:
    """Unit vector at polar angle theta (from +z) and azimuth phi (from +x), degrees."""
    t, p = np.deg2rad(float(theta_deg)), np.deg2rad(float(phi_deg))
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


def cloth_mesh(*, resolution: int = 96, folds: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A hanging curtain: positions, triangle faces and texture coordinates.

    The sheet spans x, y in [-1, 1] at the top; it is displaced along z by
    ``a(y) sin(pi folds (x + 1))`` with the amplitude ``a`` growing from 0.04
    at the top to 0.22 at the hem, and its x contracted by the folds' slack.

    Returns
    -------
    positions : ndarray, shape (r * r, 3), float32
    faces : ndarray, shape (2 (r - 1)^2, 3), uint32
        Counter-clockwise seen from +z (normals towards the camera).
    uv : ndarray, shape (r * r, 2), float32
        u along x, v from 0 at the top to 1 at the hem.
    """
    r = int(resolution)
    s = np.linspace(0.0, 1.0, r)
    u, v = np.meshgrid(s, s)  # v: 0 at the top row
    amp = 0.04 + 0.18 * v
    x = (2 * u - 1) * (1 - 0.12 * v)
    y = 1 - 2 * v
    z = amp * np.sin(np.pi * folds * 2 * u)
    pos = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    idx = np.arange(r * r).reshape(r, r)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    # Rows go down (-y) and columns right (+x): (a, c, b) is counter-clockwise seen from +z.
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    uv = np.stack([u, v], axis=-1).reshape(-1, 2).astype(np.float32)
    return pos, faces.astype(np.uint32), uv


def scene_dict(
    mi,
    bsdf: dict,
    *,
    scene: str = "sphere",
    light=(45.0, 30.0),
    envmap=None,
    ambient: float = 0.0,
    view=(0.0, 0.0),
    resolution=(512, 512),
    spp: int = 64,
    max_depth: int = 4,
    seed: int = 0,
) -> dict:
    """The ``mi.load_dict`` description of a built-in scene.

    Parameters
    ----------
    mi : module
        ``mitsuba`` with a variant set (:func:`~linbtf.render.mitsuba.import_mitsuba`).
    bsdf : dict
        The material's BSDF entry (e.g. :func:`~linbtf.render.mitsuba.bsdf_dict`).
    scene : str
        One of :data:`SCENES`.
    light : (float, float) or None
        (theta, phi) in degrees of a directional light of unit irradiance.
    envmap : path-like, optional
        Lat-long environment map (``.exr``/``.hdr``).
    ambient : float
        Radiance of a constant environment (0: none).
    view : (float, float)
        (theta, phi) of the camera in the ``patch`` scene.
    resolution : (int, int)
        (width, height) in pixels.
    spp : int
        Samples per pixel.
    max_depth : int
        Path length (2: direct light only).
    seed : int
        Sampler seed.
    """
    if scene not in SCENES:
        raise RenderError(f"unknown scene {scene!r}; choose one of {SCENES}")
    if light is None and envmap is None and not ambient > 0:
        raise RenderError("the scene needs light: a directional light, an environment map or ambient > 0")
    width, height = (int(x) for x in resolution)
    if width < 1 or height < 1:
        raise RenderError(f"resolution must be positive, got {width} x {height}")
    if int(spp) < 1:
        raise RenderError(f"spp must be >= 1, got {spp}")
    T = mi.ScalarTransform4f
    film = {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}, "pixel_format": "rgb"}
    sampler = {"type": "independent", "sample_count": int(spp), "seed": int(seed)}
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": int(max_depth), "hide_emitters": True}}
    aspect = width / height
    if bsdf.get("type") == "linbtf":
        # The pixel footprint of the camera for the mip filter (Mitsuba's path tracer gives the BSDF no ray
        # differentials): world size pixel_size + distance * pixel_angle.
        if scene == "patch":
            bsdf = dict(bsdf, pixel_size=2.0 * max(aspect, 1 / aspect) / max(width, height), pixel_angle=0.0)
        else:
            fov = 30 if scene != "cloth" else 26
            bsdf = dict(bsdf, pixel_size=0.0, pixel_angle=float(np.radians(fov)) / min(width, height))
    if scene == "patch":
        v = direction(*view)
        # Image up = +y as in the other scenes (x right, z towards the camera): the sample frame is
        # right-handed, so seen from the normal the texture's row 0 (v = 0) is at the bottom.
        up = np.array([0.0, 1.0, 0.0])
        up = up - v * (up @ v)
        if np.linalg.norm(up) < 1e-6:
            up = np.array([1.0, 0.0, 0.0])
        half = 1.0
        d["sensor"] = {
            "type": "orthographic",
            "film": film,
            "sampler": sampler,
            "to_world": T().look_at(origin=(3 * v).tolist(), target=[0, 0, 0], up=up.tolist())
            @ T().scale([half * max(aspect, 1), half * max(1 / aspect, 1), 1]),
        }
        d["shape"] = {"type": "rectangle", "bsdf": bsdf}
    else:
        d["sensor"] = {
            "type": "perspective",
            "fov": 30 if scene != "cloth" else 26,
            "fov_axis": "smaller",
            "film": film,
            "sampler": sampler,
            "to_world": T().look_at(origin=[0, 0, 5.2], target=[0, 0, 0], up=[0, 1, 0]),
        }
        if scene == "sphere":
            d["shape"] = {
                "type": "sphere",
                "bsdf": bsdf,
                "to_world": T().rotate([1, 0, 0], -90),
            }  # poles on the y axis: v runs top to bottom
        elif scene == "cylinder":
            d["shape"] = {"type": "cylinder", "radius": 0.8, "p0": [0, -1.1, 0], "p1": [0, 1.1, 0], "bsdf": bsdf}
        else:
            d["shape"] = _cloth(mi, bsdf)
    if light is not None:
        d["sun"] = {
            "type": "directional",
            "direction": (-direction(*light)).tolist(),
            "irradiance": {"type": "rgb", "value": 1.0},
        }
    if envmap is not None:
        if not Path(envmap).is_file():
            raise RenderError(f"{envmap}: no such environment map")
        d["envmap"] = {"type": "envmap", "filename": str(envmap)}
    if ambient > 0:
        d["ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": float(ambient)}}
    return d


def _cloth(mi, bsdf: dict):
    """The curtain of :func:`cloth_mesh` as a Mitsuba mesh object with ``bsdf``."""
    pos, faces, uv = cloth_mesh()
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh("cloth", len(pos), len(faces), props=props, has_vertex_normals=True, has_vertex_texcoords=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = np.ascontiguousarray(pos.ravel())
    params["faces"] = np.ascontiguousarray(faces.ravel())
    params["vertex_texcoords"] = np.ascontiguousarray(uv.ravel())
    params.update()
    mesh.recompute_vertex_normals()
    return mesh


#: Most passes a render is split into (progress and Ctrl-C are handled between passes).
MAX_PASSES = 16


def passes(spp: int, *, max_passes: int = MAX_PASSES) -> list[int]:
    """Samples per pixel of each pass of a render of ``spp`` samples: as even as possible, at most ``max_passes``."""
    k = max(1, min(int(spp), int(max_passes)))
    base, extra = divmod(int(spp), k)
    return [base + (1 if i < extra else 0) for i in range(k)]


class _DeferredInterrupt:
    """Ctrl-C during a render sets a flag instead of raising inside Mitsuba's C++ (where it would surface as
    a RuntimeError from Dr.Jit); the render loop raises KeyboardInterrupt between passes."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        import signal

        self.requested = True
        if self._old is not None:  # a second Ctrl-C is not deferred
            signal.signal(signal.SIGINT, self._old)

    def __exit__(self, *exc):
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def render(
    material,
    *,
    scene: str = "sphere",
    light=(45.0, 30.0),
    envmap=None,
    ambient: float = 0.0,
    view=(0.0, 0.0),
    resolution=(512, 512),
    spp: int = 64,
    max_depth: int = 4,
    seed: int = 0,
    variant: str | None = None,
    progress=None,
    started=None,
    **material_options,
) -> np.ndarray:
    """Render a material in a built-in scene.

    Parameters
    ----------
    material : LinearModel, Btf, Material or path-like
        What the ``linbtf`` BSDF shows (:func:`~linbtf.render.mitsuba.bsdf_dict`).
    scene, light, envmap, ambient, view, resolution, spp, max_depth, seed
        As :func:`scene_dict`.
    variant : str, optional
        Mitsuba variant (:func:`~linbtf.render.mitsuba.import_mitsuba`'s default).
    progress : callable, optional
        ``progress(done_spp, spp, seconds)``, called after each pass.
    started : callable, optional
        Called without arguments once the scene has loaded, before the first pass.
    **material_options
        ``rank``, ``scale``, ``cosine``, ``method``, ``sampler``, ``filter``, ``stochastic`` of the BSDF.

    Returns
    -------
    ndarray, shape (height, width, 3), float32
        Linear RGB radiance: the mean of the passes (:func:`passes`, seeds
        ``seed``, ``seed + 1``, ...), weighted by their samples.

    Raises
    ------
    KeyboardInterrupt
        After the pass during which Ctrl-C was pressed.
    """
    import time

    mi = import_mitsuba(variant=variant)
    d = scene_dict(
        mi,
        bsdf_dict(material, **material_options),
        scene=scene,
        light=light,
        envmap=envmap,
        ambient=ambient,
        view=view,
        resolution=resolution,
        spp=spp,
        max_depth=max_depth,
        seed=seed,
    )
    try:
        sc = mi.load_dict(d)
    except RenderError:
        raise
    except Exception as exc:  # Mitsuba reports a bad file or option as RuntimeError
        raise RenderError(f"Mitsuba cannot load the scene: {str(exc).splitlines()[-1]}") from None
    if started is not None:
        started()
    t0 = time.perf_counter()
    acc, done = None, 0
    with _DeferredInterrupt() as interrupt:
        for i, n in enumerate(passes(spp)):
            img = np.asarray(mi.render(sc, spp=int(n), seed=int(seed) + i), dtype=np.float64)
            acc = img * n if acc is None else acc + img * n
            done += n
            if interrupt.requested:
                raise KeyboardInterrupt
            if progress is not None:
                progress(done, int(spp), time.perf_counter() - t0)
    return (acc / done).astype(np.float32)


#: What ``linbtf render`` renders by default, (resolution, spp), by variant: with LLVM 19 (``llvm_*``) and
#: in ``scalar_rgb``, which evaluates the material in Python one sample at a time (about 1.7 ms a sample
#: measured), so that a default render there takes minutes, not hours.
RENDER_DEFAULTS = {"jit": ((512, 512), 64), "scalar": ((128, 128), 16)}


def default_variant() -> str:
    """``llvm_ad_rgb`` where LLVM 19 is found (:func:`~linbtf.render.mitsuba.llvm_library`), else ``scalar_rgb``."""
    from .mitsuba import llvm_library

    return "llvm_ad_rgb" if llvm_library() else "scalar_rgb"


def duration_text(seconds: float) -> str:
    """A duration as a person reads it: ``42 s``, ``17 min``, ``2.5 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def estimate_seconds(material, *, variant: str | None = None, **material_options) -> float:
    """Seconds per sample of a material, from a 16 x 16, 1 spp pilot render of the sphere (kernel build and
    compilation excluded: a second render is timed)."""
    import time

    mi = import_mitsuba(variant=variant)
    d = scene_dict(mi, bsdf_dict(material, **material_options), scene="sphere", resolution=(16, 16), spp=1, max_depth=4)
    sc = mi.load_dict(d)
    np.asarray(mi.render(sc, spp=1))
    t = time.perf_counter()
    np.asarray(mi.render(sc, spp=1, seed=1))
    return (time.perf_counter() - t) / 256


def write_image(path, rgb, *, exposure: float | None = None) -> Path:
    """Write linear RGB as ``.exr`` (linear, float32) or ``.png`` (tone-mapped sRGB), atomically.

    Parameters
    ----------
    path : path-like
        Ending in ``.exr`` or ``.png``.
    rgb : ndarray, shape (h, w, 3)
    exposure : float, optional
        PNG only: scale before sRGB encoding (default: the 99.5th percentile maps to 1).
    """
    from ..color import tonemap

    path = Path(path)
    rgb = np.asarray(rgb, dtype=np.float32)
    suffix = path.suffix.lower()
    if suffix == ".png":
        from PIL import Image

        img = Image.fromarray(np.round(tonemap(rgb, exposure=exposure) * 255).astype(np.uint8), "RGB")
        with atomic_write(path, "wb") as fh:
            img.save(fh, format="PNG")
        return path
    if suffix == ".exr":
        mi = import_mitsuba()
        tmp = path.with_name(f".{path.name}.{os.getpid()}.part.exr")
        try:
            mi.Bitmap(np.ascontiguousarray(rgb)).write(str(tmp))
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path
    raise RenderError(f"{path}: unknown image type {path.suffix!r}; write .png or .exr")


def render_figures(
    material,
    out_dir,
    *,
    scenes=("sphere", "cloth"),
    resolution: int = 96,
    spp: int = 4,
    scale: float = 3.0,
    rank: int | None = None,
    light=(45.0, 30.0),
    ambient: float = 0.15,
    variant: str | None = None,
) -> dict:
    """Render a material on a few built-in scenes into ``out_dir/render_SCENE.png`` (the demo's figures).

    Parameters
    ----------
    material : LinearModel, Btf or path-like
    out_dir : path-like
    scenes : sequence of str
    resolution, spp, scale, rank, light, ambient, variant
        As :func:`render` (square images).

    Returns
    -------
    dict
        ``files`` (scene -> path), ``seconds`` (scene -> render time), and
        the variant, resolution, spp, scale and rank used.
    """
    import time

    out_dir = Path(out_dir)
    files, seconds = {}, {}
    for name in scenes:
        t0 = time.perf_counter()
        rgb = render(
            material,
            scene=name,
            light=light,
            ambient=ambient,
            resolution=(resolution, resolution),
            spp=spp,
            max_depth=3,
            variant=variant,
            scale=scale,
            rank=rank,
        )
        seconds[name] = time.perf_counter() - t0
        files[name] = write_image(out_dir / f"render_{name}.png", rgb)
    import mitsuba as mi

    return {
        "files": {k: str(v) for k, v in files.items()},
        "seconds": seconds,
        "variant": mi.variant(),
        "resolution": resolution,
        "spp": spp,
        "scale": scale,
        "rank": rank,
    }
