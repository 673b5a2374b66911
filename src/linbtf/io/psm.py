"""The photometric-stereo photographs of ``shared/data/psm`` as one-view BTFs, and where the data sets lie.

The real data sets (``psm``, ``rti-lion``) are found in one folder, given by
argument or by the environment variable ``LINBTF_DATA`` (:func:`data_root`,
:func:`find_shared_data`); nothing is searched for.

Layout (``shared/data/psm/README.md``): ``psmImages/lights.txt`` holds the
count and then one unit light direction ``x y z`` a line (camera frame, z
towards the camera); ``psmImages/NAME.txt`` holds the count, the image paths
of object NAME (light i lit the i-th image) and last its mask path, relative
to the folder above ``psmImages``. Images are 8-bit RGB TGA whose encoding is
not stated; linbtf treats them as sRGB and says so in ``meta["encoding"]``.

As a BTF this is a one-view slice: 12 angle pairs (the 12 lights, view
(0, 0, 1)), one column per pixel.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..btf import Btf
from ..errors import FormatError
from ..sampling import Sampling
from .images import read_image

__all__ = [
    "load_psm",
    "psm_objects",
    "psm_listing",
    "PsmListing",
    "default_folder",
    "find_shared_data",
    "data_root",
    "DATA_ENV",
]


#: The one environment variable that says where the real data sets lie: a folder holding ``psm/``,
#: ``rti-lion/``, ... (e.g. ``shared/data`` beside a checkout). Nothing else is searched.
DATA_ENV = "LINBTF_DATA"


def data_root(root: str | os.PathLike | None = None) -> Path | None:
    """The folder of the real data sets: ``root`` if given, else ``$LINBTF_DATA`` (:data:`DATA_ENV`), else None.

    The results of the demo and the experiments must not depend on the folder
    they are run from, so nothing is searched for: the data come in by
    argument or by this one variable.
    """
    if root is not None:
        return Path(root)
    env = os.environ.get(DATA_ENV)
    return Path(env) if env else None


def find_shared_data(name: str, marker: str, *, root: str | os.PathLike | None = None) -> Path | None:
    """The data set ``NAME`` in the data folder (:func:`data_root`: ``root``, else ``$LINBTF_DATA``).

    Parameters
    ----------
    name : str
        The data set's folder, e.g. ``"psm"`` or ``"rti-lion"``.
    marker : str
        A file that must exist inside (e.g. ``psmImages/lights.txt``).
    root : path-like, optional
        The data folder (default ``$LINBTF_DATA``).

    Returns
    -------
    Path or None
        ``ROOT/NAME`` when its marker exists; None when no data folder is set or the set is not in it.
    """
    base = data_root(root)
    if base is None:
        return None
    cand = base / name
    return cand if (cand / marker).is_file() else None


def default_folder(*, root: str | os.PathLike | None = None) -> Path | None:
    """The psm photographs' folder (``psm`` in the data folder of :func:`data_root`), or None if absent."""
    return find_shared_data("psm", "psmImages/lights.txt", root=root)


def _root(folder: str | os.PathLike) -> Path:
    """The folder above ``psmImages`` (accepts either that folder or ``psmImages`` itself)."""
    folder = Path(folder)
    if (folder / "psmImages" / "lights.txt").is_file():
        return folder
    if (folder / "lights.txt").is_file() and folder.name == "psmImages":
        return folder.parent
    raise FormatError(f"{folder}: not a psm folder (no psmImages/lights.txt)")


def psm_objects(folder: str | os.PathLike) -> list[str]:
    """Names of the objects in a psm folder (those with a ``psmImages/NAME.txt`` list)."""
    root = _root(folder)
    return sorted(p.stem for p in (root / "psmImages").glob("*.txt") if p.name != "lights.txt")


def _read_lights(path: Path) -> np.ndarray:
    # The photograph importer's reader: the same count, horizon and line-numbered messages for both.
    from .directionfiles import read_directions

    light, _ = read_directions(path, named=False, what="lights")
    return light


class PsmListing(NamedTuple):
    """What the psm lists say of one object (:func:`psm_listing`)."""

    #: (n, 3) float64 unit light directions (the file's, renormalised: they are unit to 6 digits).
    light: np.ndarray
    #: ``psmImages/lights.txt``.
    lights_file: Path
    #: The n image paths as the list gives them (relative to the psm root).
    images: list[str]
    #: The mask's path, the list's last line.
    mask: str
    #: ``psmImages/NAME.txt``.
    list_file: Path


def psm_listing(root: Path, name: str) -> PsmListing:
    """Read and check the light list and the image list of psm object ``name`` under the psm ``root``.

    The one reader of the lists, for :func:`load_psm` and the photograph
    importer's psm layout (:func:`linbtf.io.photographs.import_photographs`).

    Parameters
    ----------
    root : Path
        The psm folder holding ``psmImages``.
    name : str
        One of :func:`psm_objects`.

    Returns
    -------
    PsmListing

    Raises
    ------
    FormatError
        An unknown object, an unreadable list, a listed image that is
        missing, image and light counts that differ, or a light far below the
        horizon; the message names the file (and line).

    Warns
    -----
    InputRepairWarning
        A count line that disagrees with the lines that follow (the lines
        are read: for the image list, the images that exist with their
        lights), or lights within
        :data:`~linbtf.io.directionfiles.HORIZON_TOLERANCE_DEG` below the
        horizon clamped to it.
    """
    images_dir = root / "psmImages"
    known = psm_objects(root)
    if name not in known:
        raise FormatError(f"{images_dir}: no psm object {name!r}; available: {known}")
    lights_file = images_dir / "lights.txt"
    light = _read_lights(lights_file)
    list_file = images_dir / f"{name}.txt"
    images, mask, light = _read_image_list(root, list_file, light, lights_file)
    return PsmListing(light, lights_file, images, mask, list_file)


def _read_image_list(root: Path, list_file: Path, light: np.ndarray, lights_file: Path):
    """The images and mask ``NAME.txt`` lists, and the lights that go with those images.

    The count line says how many images; the mask is the last line. Where the
    count disagrees with the lines, the lines are read (images, then the
    mask) and only the images that exist are kept, each with its light (light
    i lit image i), with a warning; where it agrees, a missing image is an
    error naming the line.
    """
    import warnings

    from ..errors import InputRepairWarning
    from .directionfiles import numbered_lines

    rows = numbered_lines(list_file, "image list")
    try:
        count = int(rows[0][1])
    except ValueError:
        raise FormatError(f"{list_file}: the first line (count) is not an integer: {rows[0][1]!r}") from None
    paths = rows[1:]
    if len(paths) < 2:
        raise FormatError(
            f"{list_file}: count says {count} images, so {count + 1} paths "
            f"(images, then the mask) were expected; found {len(paths)}"
        )
    images, mask = paths[:-1], paths[-1][1]
    missing = [i for i, (_, rel) in enumerate(images) if not (root / rel).is_file()]
    if count != len(images):
        skip = set(missing)
        keep = [i for i in range(len(images)) if i not in skip]
        if len(images) == len(light):
            light = light[keep]  # light i lit image i: a skipped image takes its light with it
        elif len(keep) != len(light):
            raise FormatError(
                f"{list_file}: count says {count} images but {len(images)} image lines follow, "
                f"{len(keep)} of them naming files that exist, and {lights_file} lists "
                f"{len(light)} lights"
            )
        if not keep:
            raise FormatError(
                f"{list_file}: count says {count} images but {len(images)} image lines follow, and "
                "none names a file that exists"
            )
        warnings.warn(
            f"{list_file}: count says {count} images but {len(images)} image lines follow (then the "
            f"mask): read the {len(keep)} whose files exist"
            + (
                f"; skipped line {images[missing[0]][0]} {images[missing[0]][1]!r}"
                + (f" and {len(missing) - 1} more" if len(missing) > 1 else "")
                if missing
                else ""
            ),
            InputRepairWarning,
            stacklevel=4,
        )
        images = [images[i] for i in keep]
    elif len(images) != len(light):
        raise FormatError(f"{list_file}: {count} images but {lights_file} lists {len(light)} lights")
    elif missing:
        lineno, rel = images[missing[0]]
        raise FormatError(f"{list_file}: line {lineno}: {rel!r} names no file ({root / rel}: no such image)")
    return [rel for _, rel in images], mask, light


def load_psm(
    folder: str | os.PathLike, name: str, *, masked: bool = True, linearize: bool = True, mask_threshold: int = 0
) -> Btf:
    """One object of the psm photographs as a 12-pair RGB :class:`~linbtf.btf.Btf`.

    Parameters
    ----------
    folder : path-like
        The psm folder (holding ``psmImages``), e.g. ``../shared/data/psm``,
        or ``psmImages`` itself.
    name : str
        Object: one of :func:`psm_objects` (buddha, cat, chrome, gray, horse,
        owl, rock).
    masked : bool
        True (default): only the object's pixels, one column each, in
        row-major image order; the BTF's spatial shape is then ``(1, m)``
        and ``meta["pixels"]`` maps column j to image pixel
        ``x + W * y``. False: the whole (H, W) image, background included,
        with the mask in ``meta["mask"]``.
    linearize : bool
        Undo the sRGB curve (default; the images' encoding is not stated,
        sRGB is the assumption). False keeps ``code / 255``.
    mask_threshold : int
        A pixel belongs to the object where any mask channel exceeds this
        (0: the README's "non-zero inside"; the mask's edges are
        anti-aliased, so 127 gives a tighter mask).

    Returns
    -------
    Btf
        ``data`` shape (3, 12, m), colour model ``"rgb"``, linear values in
        [0, 1]; sampling: the 12 lights of ``lights.txt`` (renormalised to
        unit length; the file's are unit to 6 digits), view (0, 0, 1) for all,
        ``grid = (12, 1)``. ``meta`` holds:

        ``encoding``
            ``"srgb-8bit"`` (linearised) or ``"linear-8bit"``, and
            ``encoding_assumed = True`` (the source states none).
        ``saturated`` : ndarray, shape (12, m), bool
            True where any channel of the 8-bit value was 255 (radiance
            unknown, at least the stored value); ``saturated_count`` its sum.
        ``mask`` : ndarray, shape (H, W), bool
            The object's mask in the full image.
        ``pixels`` : ndarray, shape (m,), int64
            Flat image index ``x + W * y`` of every column.
        ``image_shape`` : (H, W)
            The full image's height and width.
        ``source``, ``images``, ``mask_file``, ``lights_file``
            Provenance (paths as given in the lists).
        ``cosine_in_data`` : True
            Photographs contain the light's cos(theta_l)
            (:func:`linbtf.btf.cosine_in_data`).

    Raises
    ------
    FormatError
        A missing folder, list, image or mask; counts that disagree with the
        lights; images of unequal size; an empty mask. The message names the
        file.

    Examples
    --------
    >>> btf = load_psm("../shared/data/psm", "cat")        # doctest: +SKIP
    >>> btf.data.shape, btf.meta["saturated_count"]       # doctest: +SKIP
    ((3, 12, 37068), 2)
    """
    root = _root(folder)
    light, lights_file, image_paths, mask_path, _ = psm_listing(root, name)
    count = len(image_paths)

    mask_rgb, _, _ = read_image(root / mask_path, encoding="linear")
    shape = mask_rgb.shape[:2]
    mask = (np.rint(mask_rgb * 255).astype(np.int64) > mask_threshold).any(axis=2)
    if not mask.any():
        raise FormatError(f"{root / mask_path}: the mask selects no pixel (threshold {mask_threshold})")
    pixels = np.flatnonzero(mask.reshape(-1)) if masked else np.arange(mask.size)
    encoding = "srgb" if linearize else "linear"
    data = np.empty((3, count, pixels.size), dtype=np.float32)
    saturated = np.empty((count, pixels.size), dtype=bool)
    for i, rel in enumerate(image_paths):
        rgb, sat, enc = read_image(root / rel, encoding=encoding)
        if rgb.shape[:2] != shape:
            raise FormatError(
                f"{root / rel}: image size {rgb.shape[1]} x {rgb.shape[0]} differs from "
                f"the mask's {shape[1]} x {shape[0]}"
            )
        data[:, i, :] = rgb.reshape(-1, 3)[pixels].T
        saturated[i] = sat.reshape(-1)[pixels]
    view = np.tile([0.0, 0.0, 1.0], (count, 1))
    sampling = Sampling(light, view, grid=(count, 1), name="psm")
    meta = {
        "source": str(root / "psmImages" / name),
        "lights_file": str(lights_file),
        "images": image_paths,
        "mask_file": mask_path,
        "image_shape": list(shape),
        "masked": masked,
        "encoding": enc,
        "encoding_assumed": True,
        "mask": mask,
        "pixels": pixels.astype(np.int64),
        "saturated": saturated,
        "saturated_count": int(saturated.sum()),
        "provenance": "UW CSE 576 photometric-stereo data, courtesy of Steven Seitz (see psm/README.md)",
        "cosine_in_data": True,  # photographs of a lit sample contain the light's foreshortening
    }
    btf_shape = (1, pixels.size) if masked else shape
    return Btf(data, sampling, btf_shape, color_model="rgb", name=f"psm-{name}", meta=meta)
