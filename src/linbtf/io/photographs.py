"""One's own multi-light photographs as a BTF: RTI ``.lp`` folders, photometric-stereo folders,
psm lists, and several views of them.

Layouts recognised in a folder (first match wins; ``lights=`` overrides):

``*.lp`` (RTI, the format of RTI domes and the Relight/OpenLIME tools)
    First line the image count, then ``IMAGE x y z`` per image: the image's
    path (relative to the ``.lp`` file; a path that does not exist is looked
    up by its file name beside it) and its unit light direction.
``light_directions.txt`` (photometric stereo, the DiLiGenT layout)
    ``x y z`` per line, one per image; the images listed in
    ``filenames.txt`` or, without it, every image file of the folder in
    sorted order except masks and normal maps. Optional
    ``light_intensities.txt`` (``r g b`` or one value per line, one line per
    image) is divided out of each image, per channel. Optional ``mask.png``.
``lights.txt`` + ``NAME.txt`` (the psm layout, :func:`linbtf.io.load_psm`)
    The folder holding ``psmImages`` (with ``object=NAME``), ``psmImages``
    itself, or one object's image folder ``psmImages/NAME``.
``view_directions.txt`` (several views)
    One line per view, ``FOLDER x y z``: each FOLDER is a one-view folder of
    any layout above, photographed from that view direction; all views'
    images must be rectified to the same pixels (same size, same mask).

Frames: every direction is taken in the *sample frame*: z is the normal of the
sample (for a one-view capture whose camera looks along that normal, as in
RTI domes and photometric stereo, the camera frame with z towards the camera),
x and y as the file states them (image right and up for DiLiGenT and RTI).
Directions are normalised to unit length. A direction up to
:data:`HORIZON_TOLERANCE_DEG` (1 degree) below the horizon is calibration noise:
it is clamped to the horizon (z = 0, same azimuth) with an
:class:`~linbtf.errors.InputRepairWarning` that counts them; one further below
is an error naming its line.

Counts: a count line that disagrees with the lines that follow is read by the
lines (for ``.lp`` files, those whose images exist), with a warning saying how
many were read and skipped; where the count agrees, a listed image that is
missing is an error naming the file and line. A one-view folder has view (0, 0, 1)
unless ``view=`` says otherwise.

Encoding: 8-bit images are taken as sRGB and 16-bit ones as linear (the
conventions of RTI JPEGs and photometric-stereo PNGs); ``encoding="srgb"``,
``"gamma2.2"`` or ``"linear"`` overrides, and ``meta["encoding"]`` states what was used.

Masks: non-zero inside. Masked pixels become the columns (spatial shape
``(1, m)``) and keep their image coordinates in ``meta["pixels"]`` (flat index
``x + W * y``) and ``meta["image_shape"]`` (H, W), as in
:func:`linbtf.io.load_psm`, so results can be put back into the image
(:func:`linbtf.workflows.to_image`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..btf import Btf
from ..errors import FormatError
from ..sampling import Sampling
from .directionfiles import HORIZON_TOLERANCE_DEG, clamp_to_horizon, numbered_lines, read_directions
from .images import HDR_SUFFIXES, IMAGE_SUFFIXES, read_image

__all__ = [
    "import_photographs",
    "detect_layout",
    "read_directions",
    "clamp_to_horizon",
    "LAYOUTS",
    "HORIZON_TOLERANCE_DEG",
]

LAYOUTS = ("rti", "photometric-stereo", "psm", "multi-view")
_IMAGE_SUFFIXES = IMAGE_SUFFIXES + HDR_SUFFIXES
_NOT_IMAGES = re.compile(r"(^|[._-])(mask|normal|normals|albedo|depth|depths)([._-]|$)", re.IGNORECASE)


def _read_intensities(path: Path, count: int) -> np.ndarray:
    rows = numbered_lines(path, "light intensities")
    try:
        vals = [[float(v) for v in line.split()] for _, line in rows]
    except ValueError as exc:
        raise FormatError(f"{path}: a light intensity is not a number ({exc})") from None
    if len(vals) != count:
        raise FormatError(f"{path}: {len(vals)} intensity lines for {count} images")
    widths = {len(v) for v in vals}
    if widths not in ({1}, {3}):
        raise FormatError(f"{path}: every line must hold one value or three (r g b), got {sorted(widths)} values")
    arr = np.asarray(vals, dtype=np.float64)
    if arr.shape[1] == 1:
        arr = np.repeat(arr, 3, axis=1)
    bad = ~np.isfinite(arr) | (arr <= 0)
    if bad.any():
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        raise FormatError(f"{path}: line {rows[i][0]}: intensities must be positive and finite, got {rows[i][1]!r}")
    return arr


def _read_mask(path: Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    rgb, _, _ = read_image(path, encoding="linear")
    mask = (rgb > 0).any(axis=2)
    if not mask.any():
        raise FormatError(f"{path}: the mask selects no pixel")
    if shape is not None and mask.shape != shape:
        raise FormatError(
            f"{path}: the mask is {mask.shape[1]} x {mask.shape[0]} but the images are {shape[1]} x {shape[0]}"
        )
    return mask


def _psm_parts(folder: Path, obj: str | None) -> tuple[Path, str] | None:
    """(psm root, object) if ``folder`` is a psm root, ``psmImages`` or ``psmImages/NAME``."""
    from .psm import psm_objects

    if (folder / "psmImages" / "lights.txt").is_file() or (
        folder.name == "psmImages" and (folder / "lights.txt").is_file()
    ):
        root = folder if (folder / "psmImages").is_dir() else folder.parent
        if obj is None:
            raise FormatError(
                f"{folder}: a psm folder with objects {psm_objects(root)}; choose one (CLI: --object NAME)"
            )
        return root, obj
    parent = folder.parent
    if parent.name == "psmImages" and (parent / "lights.txt").is_file() and (parent / f"{folder.name}.txt").is_file():
        if obj is not None and obj != folder.name:
            raise FormatError(f"{folder}: the folder of psm object {folder.name!r}, not {obj!r}")
        return parent.parent, folder.name
    return None


def detect_layout(folder: str | os.PathLike, *, lights: str | os.PathLike | None = None) -> str:
    """Which of :data:`LAYOUTS` a folder holds (see the module); a FormatError naming what is missing."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FormatError(f"{folder}: not a folder of photographs")
    if lights is not None:
        return "rti" if str(lights).lower().endswith(".lp") else "photometric-stereo"
    if (folder / "view_directions.txt").is_file():
        return "multi-view"
    lps = sorted(folder.glob("*.lp"))
    if len(lps) > 1:
        raise FormatError(f"{folder}: several .lp files {[p.name for p in lps]}; choose one (CLI: --lights FILE)")
    if lps:
        return "rti"
    if (folder / "light_directions.txt").is_file():
        return "photometric-stereo"
    if (
        (folder / "psmImages" / "lights.txt").is_file()
        or (folder / "lights.txt").is_file()
        or (folder.parent / "lights.txt").is_file()
    ):
        return "psm"
    raise FormatError(
        f"{folder}: no light directions found (a .lp file, light_directions.txt, a psm lights.txt "
        "or view_directions.txt); name them with --lights FILE"
    )


def _lp_image(lf: Path, name: str) -> Path:
    """The image a ``.lp`` line names: relative to the ``.lp``, or by its file name beside it."""
    p = Path(name.replace("\\", "/"))
    p = p if p.is_absolute() else lf.parent / p
    if not p.is_file() and (lf.parent / p.name).is_file():
        p = lf.parent / p.name  # a dome's absolute path: the file beside the .lp
    return p


def _image_files(folder: Path) -> list[Path]:
    listing = folder / "filenames.txt"
    if listing.is_file():
        rows = numbered_lines(listing, "image list")
        for lineno, line in rows:
            if not (folder / line).is_file():
                raise FormatError(f"{listing}: line {lineno}: {line!r} names no file")
        return [folder / line for _, line in rows]
    files = sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and p.suffix.lower() in _IMAGE_SUFFIXES and not _NOT_IMAGES.search(p.stem)
    )
    if not files:
        raise FormatError(f"{folder}: no image files ({', '.join(_IMAGE_SUFFIXES)})")
    return files


def _one_view(folder: Path, layout: str, *, lights, intensities, mask, encoding, obj, progress):
    """Images, light directions, intensities and mask of one view: a dict for :func:`_assemble`."""
    if layout == "psm":
        parts = _psm_parts(folder, obj)
        if parts is None:
            raise FormatError(f"{folder}: not a psm folder (psmImages/lights.txt and NAME.txt)")
        root, name = parts
        from .psm import psm_listing

        listing = psm_listing(root, name)
        return dict(
            images=[root / p for p in listing.images],
            light=listing.light,
            lights_file=listing.lights_file,
            intensities=None,
            mask_file=Path(mask) if mask else root / listing.mask,
            name=f"psm-{name}",
        )
    if layout == "rti":
        lf = Path(lights) if lights else sorted(folder.glob("*.lp"))[0]
        light, names = read_directions(lf, named=True, exists=lambda n: _lp_image(lf, n).is_file())
        images = [_lp_image(lf, n) for n in names]
        name = lf.stem if lf.stem not in ("dirs", "lights") else folder.name
    else:
        lf = Path(lights) if lights else folder / "light_directions.txt"
        light, names = read_directions(lf, exists=lambda n: (folder / n).is_file())
        if names is not None:
            images = [folder / n for n in names]
        else:
            images = _image_files(folder)
        if len(images) != len(light):
            raise FormatError(f"{lf}: {len(light)} light directions for {len(images)} images in {folder}")
        name = folder.name
    if intensities is None and (folder / "light_intensities.txt").is_file() and lights is None:
        intensities = folder / "light_intensities.txt"
    ints = _read_intensities(Path(intensities), len(images)) if intensities is not None else None
    if mask is None:
        found = [p for p in (folder / "mask.png", folder / "mask.tga", folder / "mask.bmp") if p.is_file()]
        mask = found[0] if found else None
    return dict(
        images=images,
        light=light,
        lights_file=lf,
        intensities=Path(intensities) if intensities else None,
        intensity_values=ints,
        mask_file=Path(mask) if mask else None,
        name=name,
    )


def _read_view(spec: dict, encoding: str, progress: bool, label: str = ""):
    """The (3, k, H*W) linear images of one view, saturation counts, encodings and the mask."""
    from tqdm.auto import tqdm

    data, saturated, encodings, shape = None, [], set(), None
    ints = spec.get("intensity_values")
    for i, p in enumerate(tqdm(spec["images"], desc=f"images{label}", unit="image", disable=not progress)):
        rgb, sat, enc = read_image(p, encoding=encoding)
        if shape is None:
            shape = rgb.shape[:2]
            data = np.empty((3, len(spec["images"]), shape[0] * shape[1]), dtype=np.float32)
        elif rgb.shape[:2] != shape:
            raise FormatError(
                f"{p}: image size {rgb.shape[1]} x {rgb.shape[0]} differs from "
                f"{spec['images'][0]}'s {shape[1]} x {shape[0]}"
            )
        flat = rgb.reshape(-1, 3).T.astype(np.float64)
        if ints is not None:
            flat = flat / ints[i][:, None]
        data[:, i, :] = flat
        saturated.append(int(sat.sum()))
        encodings.add(enc)
    mask = _read_mask(spec["mask_file"], shape) if spec.get("mask_file") else None
    return data, saturated, encodings, shape, mask


def import_photographs(
    folder: str | os.PathLike,
    *,
    lights: str | os.PathLike | None = None,
    intensities: str | os.PathLike | None = None,
    mask: str | os.PathLike | None = None,
    view=None,
    encoding: str = "auto",
    object: str | None = None,
    progress: bool = False,
) -> Btf:
    """A folder of multi-light photographs (one view or several) as an RGB :class:`~linbtf.btf.Btf`.

    Parameters
    ----------
    folder : path-like
        A folder in one of :data:`LAYOUTS` (see the module).
    lights : path-like, optional
        The light directions file (``.lp`` or ``x y z`` lines), instead of
        the one found in the folder (one-view layouts).
    intensities : path-like, optional
        Per-image light intensities to divide out (default:
        ``light_intensities.txt`` where present).
    mask : path-like, optional
        A mask image (non-zero inside), instead of ``mask.png``.
    view : array_like, shape (3,), optional
        The view direction of a one-view folder in the sample frame (default
        (0, 0, 1)); refused for multi-view folders, which state theirs.
    encoding : {"auto", "srgb", "gamma2.2", "linear"}
        Transfer function of integer images (``auto``: sRGB for 8 bits,
        linear for 16; ``gamma2.2``: a pure power curve).
    object : str, optional
        The psm object (psm layout only; refused elsewhere).
    progress : bool
        A progress bar over images.

    Returns
    -------
    Btf
        ``data`` (3, n, m) linear float32, colour model ``rgb``; rows light
        fastest then view (``grid = (lights, views)`` where every view has the
        same lights). ``meta``: ``layout``, ``source``, ``images``,
        ``lights_file``, ``encoding``, ``encoding_assumed``,
        ``saturated_count`` and ``saturated_per_image``,
        ``intensities_divided``, ``cosine_in_data`` (True: photographs contain
        the light's cos(theta_l)), and for masked data ``mask``, ``pixels`` and
        ``image_shape``.

    Raises
    ------
    FormatError
        No recognisable layout, counts that disagree, unreadable or
        unequal images, an empty mask, a direction below the horizon, or an
        option that does not apply to the layout; the message names the file.
    """
    folder = Path(folder)
    layout = detect_layout(folder, lights=lights)
    if object is not None and layout != "psm":
        raise FormatError(f"{folder}: object= (--object) applies to the psm layout, not to a {layout} folder")
    if layout == "psm" and (lights is not None or intensities is not None):
        raise FormatError(f"{folder}: a psm folder names its own lights; --lights/--intensities do not apply")
    if layout == "multi-view":
        if lights is not None or view is not None:
            raise FormatError(
                f"{folder}: a multi-view folder gives each view's lights and its view direction "
                "(view_directions.txt); --lights/--view do not apply"
            )
        vf = folder / "view_directions.txt"
        views, names = read_directions(vf, named=True, what="view directions", exists=lambda n: (folder / n).is_dir())
        specs = []
        for name in names:
            sub = folder / name
            sub_layout = detect_layout(sub)
            if sub_layout == "multi-view":
                raise FormatError(f"{sub}: views cannot nest (view_directions.txt inside a view)")
            specs.append(
                _one_view(
                    sub,
                    sub_layout,
                    lights=None,
                    intensities=None,
                    mask=mask,
                    encoding=encoding,
                    obj=None,
                    progress=progress,
                )
            )
        top_mask = folder / "mask.png" if mask is None and (folder / "mask.png").is_file() else None
        if top_mask is not None:
            for s in specs:
                s["mask_file"] = top_mask
        name = folder.name
    else:
        if view is None:
            v = np.array([0.0, 0.0, 1.0])
        else:
            v = np.asarray(view, dtype=np.float64).reshape(-1)
            if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0 or v[2] <= 0:
                raise FormatError(f"view direction {view!r} must be three finite numbers with z > 0 (sample frame)")
            v = v / np.linalg.norm(v)
        views = v[None]
        spec = _one_view(
            folder,
            layout,
            lights=lights,
            intensities=intensities,
            mask=mask,
            encoding=encoding,
            obj=object,
            progress=progress,
        )
        specs = [spec]
        names = None
        name = spec["name"]
    blocks, lights_rows, views_rows, saturated, encodings = [], [], [], [], set()
    shape, the_mask = None, None
    for k, spec in enumerate(specs):
        data, sat, enc, shp, msk = _read_view(spec, encoding, progress, f" view {k}" if len(specs) > 1 else "")
        if shape is None:
            shape, the_mask = shp, msk
        else:
            if shp != shape:
                raise FormatError(
                    f"{spec['images'][0]}: view {names[k]!r} is {shp[1]} x {shp[0]}, the first view "
                    f"{shape[1]} x {shape[0]} (views must be rectified to the same pixels)"
                )
            if (msk is None) != (the_mask is None) or (msk is not None and not np.array_equal(msk, the_mask)):
                raise FormatError(
                    f"{spec.get('mask_file') or specs[k]['images'][0]}: view {names[k]!r} has another "
                    "mask than the first view (one mask for all views: mask.png beside "
                    "view_directions.txt)"
                )
        blocks.append(data)
        lights_rows.append(spec["light"])
        views_rows.append(np.repeat(views[k][None], len(spec["light"]), axis=0))
        saturated += sat
        encodings |= enc
    same_lights = all(len(L) == len(lights_rows[0]) and np.allclose(L, lights_rows[0], atol=1e-9) for L in lights_rows)
    light_all = np.concatenate(lights_rows)
    view_all = np.concatenate(views_rows)
    grid = (len(lights_rows[0]), len(specs)) if same_lights else None
    sampling = Sampling(light_all, view_all, grid=grid, name=f"{layout}-{len(light_all)}")
    data = np.concatenate(blocks, axis=1)
    del blocks
    pixels = None
    if the_mask is not None:
        pixels = np.flatnonzero(the_mask.reshape(-1))
        data = np.ascontiguousarray(data[:, :, pixels])
    neg = data < 0
    if neg.any():
        c, r, j = np.argwhere(neg)[0]
        raise FormatError(
            f"{folder}: negative radiance {data[c, r, j]:.6g} at channel {'RGB'[c]}, image {r}, pixel {j}"
        )
    enc_text = ",".join(sorted(encodings))
    meta = {
        "layout": layout,
        "source": str(folder),
        "images": [str(p) for s in specs for p in s["images"]],
        "lights_file": [str(s["lights_file"]) for s in specs] if len(specs) > 1 else str(specs[0]["lights_file"]),
        "encoding": enc_text,
        "encoding_assumed": encoding == "auto" and "float" not in enc_text,
        "saturated_count": int(sum(saturated)),
        "saturated_per_image": saturated,
        "intensities_divided": [str(s["intensities"]) for s in specs if s.get("intensities")] or None,
        "image_shape": [int(shape[0]), int(shape[1])],
        "frame": "sample (z = normal)",
        "cosine_in_data": True,
    }  # photographs of a lit sample contain the light's foreshortening
    if pixels is not None:
        meta.update(mask=the_mask, pixels=pixels.astype(np.int64), masked=True, mask_file=str(specs[0]["mask_file"]))
        btf_shape = (1, int(pixels.size))
    else:
        btf_shape = shape
    return Btf(data, sampling, btf_shape, color_model="rgb", name=name, meta=meta)
