"""Textures of a BTF or a model as images: PNG in sRGB at a stated exposure, OpenEXR in linear float.

The texture of one (light, view) pair is evaluated with the shared
:func:`linbtf.render.texture` (the viewer's and the Mitsuba plugin's
evaluation: the same interpolation, the same colour decoding), at a measured
pair chosen by index, or at any direction -- the nearest measured pair or
interpolated between measured ones, and the result says which. Masked
photographs are put back into their image (black outside the mask).

Indices: ``view`` indexes the sampling's distinct view directions (in order
of first appearance), ``light`` the lights measured from that view; on a
tensor-product sampling (ubo2014, ubo2003) row = light + nL * view.

Values below zero that a lossy model decodes to are floored at zero and
counted (PNG clips them anyway; an EXR of radiance holds none).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..btf import Btf
from ..errors import ArgumentError, ColorError, FormatError, ShapeError
from ..model import LinearModel, rank_label, rank_value
from ..sampling import cartesian_to_spherical

__all__ = [
    "export",
    "Exported",
    "pair_directions",
    "light_outputs",
    "write_png",
    "write_exr",
    "IMAGE_FORMATS",
    "LIGHT_FIELD",
]

IMAGE_FORMATS = (".png", ".exr")
_EXR_HINT = "pip install 'linbtf[hdr]'"


@dataclass
class Exported:
    """What :func:`export` wrote: one entry per image."""

    images: list = field(default_factory=list)

    def lines(self) -> list[str]:
        return [_describe(e) for e in self.images]


def _deg(v) -> str:
    t, p = cartesian_to_spherical(np.asarray(v, dtype=np.float64)[None])
    return f"theta {np.degrees(t[0]):.1f}, phi {np.degrees(p[0]) % 360:.1f}"


def _describe(e: dict) -> str:
    how = {
        "measured": f"measured pair row {e['rows'][0]}",
        "nearest": f"nearest measured pair row {e['rows'][0]}",
        "interpolated": "interpolated between measured rows "
        + ", ".join(f"{r} ({w:.3f})" for r, w in zip(e["rows"], e["weights"])),
        # The smooth model weighs every light of the blended views (weights may be negative): too many to list.
        "smooth": f"smooth angular model over {len(e['rows'])} measured rows",
    }[e["method"]]
    exp = (
        (
            f", exposure {e['exposure']:.4g}"
            + (" (auto: the capture's 99.5th percentile to white)" if e["exposure_auto"] else "")
        )
        if e["format"] == "png"
        else ", linear float"
    )
    rank = f", rank {rank_label(e['rank'])}" if e["rank"] is not None else ""
    floor = f", {e['floored']} negative values floored at 0" if e["floored"] else ""
    return f"wrote {e['path']}: light ({_deg(e['light'])}) view ({_deg(e['view'])}), {how}{rank}{exp}{floor}"


def pair_directions(sampling, light, view):
    """Resolve ``light``/``view`` (an index, a unit vector or None) to directions and the measured row.

    Returns
    -------
    light, view : ndarray, shape (3,)
    row : int or None
        The measured row when both were indices (or defaults), else None.
    """
    from ..render import pair_interpolator

    interp = pair_interpolator(sampling)
    nv = len(interp.view_rows)
    vi = 0 if view is None else view
    if isinstance(vi, (int, np.integer)):
        if not 0 <= vi < nv:
            raise ShapeError(f"view index {vi} outside [0, {nv}) (the sampling's distinct views)")
        vrows = interp.view_rows[int(vi)]
        vdir = sampling.view[vrows[0]]
    else:
        vrows, vdir = None, np.asarray(vi, dtype=np.float64)
    li = 0 if light is None else light
    if isinstance(li, (int, np.integer)):
        if vrows is None:
            raise ArgumentError(
                "a light index needs a view index (the lights are numbered per measured view); "
                "give the light as THETA,PHI or X,Y,Z"
            )
        if not 0 <= li < len(vrows):
            raise ShapeError(f"light index {li} outside [0, {len(vrows)}) (lights measured from view {vi})")
        row = int(vrows[int(li)])
        return sampling.light[row], vdir, row
    return np.asarray(li, dtype=np.float64), vdir, None


def _texture(src, light, view, *, rank, method):
    from ..render import direction_weights, texture

    rows, w = direction_weights(src, light[None], view[None], method=method)
    rows, w = rows[0], w[0]
    keep = w != 0  # the smooth method's weights may be negative
    # Sum the weights of repeated rows (several slots can name the same measured pair).
    uniq = {}
    for r, x in zip(rows[keep], w[keep]):
        uniq[int(r)] = uniq.get(int(r), 0.0) + float(x)
    if len(uniq) == 1 and method == "interpolate":
        only = next(iter(uniq))
        exact = np.allclose(src.sampling.light[only], light, atol=1e-9) and np.allclose(
            src.sampling.view[only], view, atol=1e-9
        )
        how = "measured" if exact else "nearest"
    else:
        how = {"nearest": "nearest", "smooth": "smooth"}.get(method, "interpolated")
    tex = texture(src, light, view, rank=rank, method=method)
    return tex, how, list(uniq), list(uniq.values())


def write_png(path, rgb: np.ndarray, exposure: float) -> None:
    """Linear RGB (H, W, 3) times ``exposure``, sRGB-encoded (IEC 61966-2-1), as an 8-bit PNG (atomic)."""
    from PIL import Image

    from .._atomic import atomic_write
    from ..color import srgb_encode

    codes = np.rint(srgb_encode(rgb * exposure) * 255).astype(np.uint8)
    with atomic_write(path) as fh:
        Image.fromarray(codes, "RGB").save(fh, format="PNG")


def write_exr(path, rgb: np.ndarray) -> None:
    """Linear RGB (H, W, 3) as a float32 OpenEXR file (atomic; needs the ``hdr`` extra)."""
    try:
        import OpenEXR
    except ImportError:
        raise FormatError(f"{path}: writing .exr needs the OpenEXR package; {_EXR_HINT}") from None
    import contextlib
    import tempfile

    from .._atomic import announce, umask_mode

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part.exr", dir=path.parent)
    announce("temporary", tmp)
    os.close(fd)
    try:
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}) as f:
            f.write(tmp)  # the bindings write to a path: a temporary one beside the target, then renamed
        os.chmod(tmp, umask_mode(0o666))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


#: The field of an output name that :func:`light_outputs` replaces by each light's position (0, 1, ...).
LIGHT_FIELD = "{i}"


def light_outputs(output: str | os.PathLike, count: int) -> list[Path]:
    """The image files of ``count`` lights exported in one call: ``output`` with :data:`LIGHT_FIELD` replaced
    by each light's position (0 to count - 1), or, without the field, ``NAME-0.png``, ``NAME-1.png``, ...
    beside ``NAME.png``.

    Raises
    ------
    ArgumentError
        An output that is not an image file (.png, .exr), or a field elsewhere than in the file name.
    """
    output = Path(output)
    if output.suffix.lower() not in IMAGE_FORMATS:
        raise ArgumentError(f"{output}: several lights are written as image files (NAME.png, NAME-{{i}}.exr)")
    if LIGHT_FIELD in str(output.parent):
        raise ArgumentError(f"{output}: {LIGHT_FIELD} belongs in the file name, not in the folder")
    name = output.name if LIGHT_FIELD in output.name else f"{output.stem}-{LIGHT_FIELD}{output.suffix}"
    return [output.with_name(name.replace(LIGHT_FIELD, str(i))) for i in range(count)]


def export(
    source,
    output: str | os.PathLike,
    *,
    light=None,
    view=None,
    rank: int | None = None,
    method: str = "interpolate",
    exposure: float | None = None,
    fmt: str | None = None,
    lights=None,
) -> Exported:
    """Write textures of a BTF or a model as images.

    Parameters
    ----------
    source : path-like, Btf or LinearModel
        Any readable file (a ``.btf`` is evaluated from its factors).
    output : path-like
        ``img.png`` or ``img.exr``: one texture; an existing folder or a path
        without an image extension: one image per measured light of ``view``
        (every light of view 0 by default), named ``row{r:05d}.{fmt}``.
    light, view : int, array_like (3,) or None
        Index (see the module) or a unit direction in the sample frame;
        default index 0 each.
    lights : sequence of (int or array_like (3,)), optional
        Several lights (instead of ``light``) of one view, one image each,
        named by :func:`light_outputs` from ``output`` (an image file); all
        written with one exposure, as a folder's images are.
    rank : int, optional
        A model's first ``rank`` components (refused for a BTF).
    method : {"interpolate", "nearest"}
        For directions between the measured ones.
    exposure : float, optional
        PNG: linear scale before sRGB encoding; default: the capture's own
        (:func:`linbtf.render.capture_exposure`: the 99.5th percentile of its
        measured images maps to white, the same for every light, the viewer
        and the Relight export; stated in the result).
    fmt : {"png", "exr"}, optional
        Image format of a folder output (default png).

    Returns
    -------
    Exported
        Per image: path, directions, method (``measured``, ``nearest`` or
        ``interpolated``), rows and weights, rank, exposure, floored count.
    """
    from ..render import METHODS, pair_interpolator
    from .layout import to_image

    if method not in METHODS:
        raise ArgumentError(f"method must be one of {METHODS}, got {method!r}")
    if exposure is not None and not (np.isfinite(exposure) and exposure > 0):
        raise ArgumentError(f"exposure must be a positive number, got {exposure!r}")
    from .comparison import read_appearance

    src, _ = read_appearance(source, what="export")
    if isinstance(src, Btf) and rank is not None:
        raise ArgumentError(f"{src.name}: --rank applies to a model, not to a BTF (it has no components)")
    if src.color_model == "custom":
        raise ColorError(f"{src.name}: custom channels have no colour to export")
    output = Path(output)
    suffix = output.suffix.lower()
    jobs = []
    if lights is not None and light is not None:
        raise ArgumentError("light= and lights= are exclusive: one light, or several")
    if lights is not None:
        for path, each in zip(light_outputs(output, len(lights)), lights):
            jobs.append((path, *pair_directions(src.sampling, each, view)))
        if fmt is not None and f".{fmt}" != suffix:
            raise ArgumentError(f"{output}: the extension says {suffix[1:]}, --format says {fmt}")
        kind = suffix[1:]
    elif suffix in IMAGE_FORMATS:
        if fmt is not None and f".{fmt}" != suffix:
            raise ArgumentError(f"{output}: the extension says {suffix[1:]}, --format says {fmt}")
        jobs.append((output, *pair_directions(src.sampling, light, view)))
        kind = suffix[1:]
    else:
        if output.suffix and not output.is_dir():
            raise FormatError(f"{output}: unknown image extension {output.suffix!r}; use .png, .exr or a folder")
        if light is not None:
            raise ArgumentError("a folder output holds every light of one view; --light applies to one image")
        kind = fmt or "png"
        if kind not in ("png", "exr"):
            raise ArgumentError(f"image format must be png or exr, got {kind!r}")
        interp = pair_interpolator(src.sampling)
        vi = 0 if view is None else view
        if not isinstance(vi, (int, np.integer)):
            raise ArgumentError("a folder output takes the view by index (--view INDEX)")
        _, _, _ = pair_directions(src.sampling, 0, vi)
        for k, row in enumerate(interp.view_rows[int(vi)]):
            jobs.append((output / f"row{int(row):05d}.{kind}", *pair_directions(src.sampling, k, vi)))
    rendered = []
    for path, ldir, vdir, row in jobs:
        tex, how, rows, weights = _texture(src, ldir, vdir, rank=rank, method="nearest" if row is not None else method)
        if row is not None:
            how = "measured"
        floored = int((tex < 0).sum())
        image = to_image(np.maximum(tex, 0.0).reshape(-1, 3), src, fill=0.0)
        e = {
            "path": str(path),
            "format": kind,
            "light": [float(v) for v in ldir],
            "view": [float(v) for v in vdir],
            "method": how,
            "rows": rows,
            "weights": weights,
            "floored": floored,
            "rank": rank_value(src.channel_ranks(rank)) if isinstance(src, LinearModel) else None,
        }
        rendered.append((e, image))
    if kind == "png":
        if exposure is None:
            from ..render import capture_exposure

            # The capture's one exposure (linbtf.render.exposure), whatever the light: every export of it,
            # the viewer and the Relight export compare by eye.
            exposure, auto = capture_exposure(src), True
        else:
            auto = False
    elif exposure is not None:
        raise ArgumentError(f"{output}: --exposure applies to PNG; an EXR holds linear radiance unscaled")
    result = Exported()
    for e, image in rendered:
        if kind == "png":
            assert exposure is not None  # chosen above for every PNG
            e.update(exposure=float(exposure), exposure_auto=auto)
            write_png(e["path"], image, exposure)
        else:
            e.update(exposure=None, exposure_auto=False)
            write_exr(e["path"], image)
        result.images.append(e)
    return result
