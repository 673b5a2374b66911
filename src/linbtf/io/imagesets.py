"""Image sets as BTFs: angle-named UBO2003/ATRIUM folders or zips, and image stacks with a sampling JSON.

Angle-named sets
    One rectified image per angle pair, named by the angles in degrees:
    ``tl{:03} pl{:03} tv{:03} pv{:03}.jpg`` (theta/phi of light and view; the
    UBO2003 and ATRIUM databases; ``_`` or no separator also accepted,
    ``.png``/``.tga``/``.hdr``/``.exr`` too), in a folder or a zip file.
    The Bonn database's own names read as they are: a running number first
    (``UBO2003/MANYFILES/tv030_pv030/00008 tl000 pl000 tv030 pv030.jpg``), and
    per-view folders ``tvNNN_pvNNN`` whose files name the light alone
    (``tl000 pl000.jpg``); a file whose name and folder state different views
    is an error. The set must be a tensor product (the same lights for every
    view); rows are ordered light fastest, lights and views in ascending
    (theta, phi).

Encodings
    8-bit images are display-encoded; which curve is not in the files. The
    default is ``srgb`` (the standard curve of JPEG and PNG files without a
    profile, and of the Bonn database's published JPEGs); ``gamma2.2`` reads
    them as other BTF tools do (a pure power: darker in the shadows, 28 % at
    code 32, within 2.5 % above mid grey), ``linear`` as codes / max (:data:`ENCODING_CHOICES`; CLI:
    ``--encoding``).

Image stacks
    A folder or zip holding ``sampling.json`` and the images it lists:

    .. code-block:: json

        {"format": "linbtf-image-stack", "version": 1,
         "images": ["img000.png", "img001.png"],
         "sampling": "ubo2003",
         "encoding": "srgb",
         "mask": "mask.png"}

    ``images`` gives one file per row of the sampling, in row order;
    ``sampling`` is a preset name or a linbtf sampling description
    (:meth:`linbtf.sampling.Sampling.to_dict`), or the stack gives
    ``light`` and ``view`` (n x 3 lists, optionally ``grid``) directly.
    ``encoding`` (``srgb`` by default, or ``linear``) applies to integer
    images; ``mask`` (optional) selects pixels (non-zero inside), which become
    the columns as in :func:`linbtf.io.load_psm`. ``cosine_in_data``
    (optional, default ``true``: photographs of a lit sample contain it) says
    whether the images include the light's cos(theta_l), e.g. ``false`` for
    images rendered from an ABRDF.

Every BTF states its encoding in ``meta["encoding"]`` and flags saturated
values (the format's largest code in any channel) in ``meta["saturated"]``
(an (n, m) boolean array).
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import re
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np

from ..btf import Btf
from ..errors import FormatError, LinbtfError
from ..sampling import Sampling, spherical_to_cartesian
from .images import HDR_SUFFIXES, IMAGE_SUFFIXES, read_image

__all__ = [
    "read_image_set",
    "is_image_set",
    "ANGLE_NAME",
    "STACK_FILE",
    "ENCODING_CHOICES",
    "DEFAULT_ENCODING",
    "default_encoding",
]

#: Encodings an image set may be read with (:func:`read_image_set`, ``--encoding``).
ENCODING_CHOICES = ("srgb", "gamma2.2", "linear")
#: What 8-bit images of a set are taken as unless told otherwise (see the module: the standard curve).
DEFAULT_ENCODING = "srgb"
_ENCODING = contextvars.ContextVar("linbtf_image_set_encoding", default=None)


@contextlib.contextmanager
def default_encoding(encoding: str | None):
    """Within the block, image sets read without an ``encoding=`` use ``encoding`` (None: as before).

    How the CLI's ``--encoding`` reaches every reader of an image set (``io.read``, the readers of models
    and materials) without each passing it on.
    """
    if encoding is not None and encoding not in ENCODING_CHOICES:
        raise FormatError(f"unknown image-set encoding {encoding!r}; choose one of {ENCODING_CHOICES}")
    token = _ENCODING.set(encoding)
    try:
        yield
    finally:
        _ENCODING.reset(token)


_NUM = r"(\d+(?:\.\d+)?)"
#: ``tl075 pl345 tv060 pv000.jpg`` and variants (separator space, underscore or none), optionally after the
#: running number the Bonn database puts first (``00008 tl000 pl000 tv030 pv030.jpg``).
ANGLE_NAME = re.compile(rf"^(?:\d+[ _-]?)?tl{_NUM}[ _]?pl{_NUM}[ _]?tv{_NUM}[ _]?pv{_NUM}\.([A-Za-z]+)$", re.IGNORECASE)
#: A file named by the light alone (``[00008 ]tl000 pl000.jpg``) inside a per-view folder ...
LIGHT_NAME = re.compile(rf"^(?:\d+[ _-]?)?tl{_NUM}[ _]?pl{_NUM}\.([A-Za-z]+)$", re.IGNORECASE)
#: ... named by the view (``tv030_pv030``, as UBO2003's and ATRIUM's per-view folders).
VIEW_FOLDER = re.compile(rf"^tv{_NUM}[ _]?pv{_NUM}$", re.IGNORECASE)
STACK_FILE = "sampling.json"
_STACK_FORMAT = "linbtf-image-stack"
_SUFFIXES = IMAGE_SUFFIXES + HDR_SUFFIXES


class _Source:
    """A folder or a zip archive: names relative to its root, and their bytes."""

    def __init__(self, path: Path):
        self.path = path
        self.zip = None
        if path.is_dir():
            self.names = sorted(p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file())
        elif path.is_file() and zipfile.is_zipfile(path):
            try:
                self.zip = zipfile.ZipFile(path)
                self.names = sorted(i.filename for i in self.zip.infolist() if not i.is_dir())
            except (zipfile.BadZipFile, OSError) as exc:
                raise FormatError(f"{path}: corrupt zip archive ({exc})") from None
        else:
            raise FormatError(f"{path}: not a folder or a zip archive of images")

    def label(self, name: str) -> str:
        return f"{self.path}:{name}" if self.zip else str(self.path / name)

    def data(self, name: str) -> bytes | None:
        if self.zip is None:
            return None
        try:
            return self.zip.read(name)
        except KeyError:
            raise FormatError(f"{self.label(name)}: no such file in the archive") from None
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
            raise FormatError(f"{self.label(name)}: corrupt archive member ({exc})") from None

    def image(self, name: str, encoding: str):
        if self.zip is None and not (self.path / name).is_file():
            raise FormatError(f"{self.label(name)}: no such image file")
        return read_image(self.path / name, encoding=encoding, source=self.label(name), data=self.data(name))

    def text(self, name: str) -> str:
        raw = self.data(name) if self.zip else (self.path / name).read_bytes()
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FormatError(f"{self.label(name)}: not UTF-8 text ({exc})") from None

    def close(self):
        if self.zip is not None:
            self.zip.close()


def _angle_key(name: str) -> tuple[float, float, float, float] | None:
    """(theta_l, phi_l, theta_v, phi_v) from an image's name (and its per-view folder's), or None."""
    path = PurePosixPath(name)
    m = ANGLE_NAME.match(path.name)
    if m and f".{m.group(5).lower()}" in _SUFFIXES:
        key = tuple(float(g) for g in m.groups()[:4])
        v = VIEW_FOLDER.match(path.parent.name)
        if v and (float(v.group(1)), float(v.group(2))) != key[2:]:
            raise FormatError(
                f"{name!r} names view tv{key[2]:03g} pv{key[3]:03g} inside the folder of view {path.parent.name!r}"
            )
        return key
    m, v = LIGHT_NAME.match(path.name), VIEW_FOLDER.match(path.parent.name)
    if m and v and f".{m.group(3).lower()}" in _SUFFIXES:
        return (float(m.group(1)), float(m.group(2)), float(v.group(1)), float(v.group(2)))
    return None


def _angle_files(names) -> dict[tuple[float, float, float, float], str]:
    found = {}
    for name in names:
        key = _angle_key(name)
        if key is not None:
            if key in found:
                raise FormatError(f"two images for the same angles {key}: {found[key]!r} and {name!r}")
            found[key] = name
    return found


def is_image_set(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder or zip of angle-named images or an image stack."""
    path = Path(path)
    try:
        src = _Source(path)
    except LinbtfError:
        return False
    try:
        return any(PurePosixPath(n).name == STACK_FILE for n in src.names) or bool(_angle_files(src.names))
    except LinbtfError:
        return True  # an angle-named set with a problem: reading it reports the problem
    finally:
        src.close()


def read_image_set(path: str | os.PathLike, *, encoding: str | None = None, progress: bool = False) -> Btf:
    """A folder or zip of images as an RGB :class:`Btf` (angle-named set or image stack).

    Parameters
    ----------
    path : path-like
        Folder or ``.zip``.
    encoding : {"srgb", "gamma2.2", "linear"}, optional
        Transfer function of integer images; default: the one of an enclosing
        :func:`default_encoding`, else the stack's JSON field, else
        :data:`DEFAULT_ENCODING` (``srgb``).
    progress : bool
        A progress bar over images.

    Returns
    -------
    Btf
        ``data`` (3, n, m) linear float32, colour model ``rgb``; ``meta``
        with ``encoding``, ``saturated`` (n, m) bool, ``saturated_count``,
        ``cosine_in_data`` (angle-named sets: True; stacks: their field),
        ``images`` (file per row) and, for masked stacks, ``mask``,
        ``pixels`` and ``image_shape`` (as :func:`linbtf.io.load_psm`).

    Raises
    ------
    FormatError
        Images of unequal size, missing angles (a light missing for some
        view), an image count that disagrees with the sampling, unreadable
        images or JSON; the message names the file and the field.
    """
    path = Path(path)
    encoding = encoding or _ENCODING.get()
    if encoding is not None and encoding not in ENCODING_CHOICES:
        raise FormatError(f"{path}: unknown encoding {encoding!r}; choose one of {ENCODING_CHOICES}")
    src = _Source(path)
    try:
        stacks = [n for n in src.names if PurePosixPath(n).name == STACK_FILE]
        if stacks:
            if len(stacks) > 1:
                raise FormatError(f"{path}: several {STACK_FILE} files: {stacks}")
            return _read_stack(src, stacks[0], encoding, progress)
        try:
            files = _angle_files(src.names)
        except FormatError as exc:
            raise FormatError(f"{path}: {exc}") from None
        if not files:
            raise FormatError(f"{path}: no {STACK_FILE} and no images named 'tlNNN plNNN tvNNN pvNNN.ext'")
        return _read_angle_set(src, files, encoding or DEFAULT_ENCODING, progress)
    finally:
        src.close()


def _read_angle_set(src: _Source, files: dict, encoding: str, progress: bool) -> Btf:
    views = sorted({k[2:] for k in files})
    lights = sorted({k[:2] for k in files})
    missing = [(lt, v) for v in views for lt in lights if lt + v not in files]
    if missing:
        (tl, pl), (tv, pv) = missing[0]
        raise FormatError(
            f"{src.path}: missing angles: {len(missing)} of {len(lights)} x {len(views)} light/view combinations "
            f"have no image, first tl{tl:03g} pl{pl:03g} tv{tv:03g} pv{pv:03g} (the set must repeat the same "
            "lights for every view)"
        )
    for what, angles in (("light", lights), ("view", views)):
        bad = [a for a in angles if a[0] > 90]
        if bad:
            raise FormatError(f"{src.path}: {what} theta {bad[0][0]:g} degrees is below the horizon (> 90)")
    names = [files[lt + v] for v in views for lt in lights]
    rad = np.deg2rad
    ld = spherical_to_cartesian(rad([a[0] for a in lights]), rad([a[1] for a in lights]))
    vd = spherical_to_cartesian(rad([a[0] for a in views]), rad([a[1] for a in views]))
    sampling = Sampling.tensor(ld, vd, name=f"images-{len(lights)}x{len(views)}")
    return _assemble(src, names, sampling, encoding, None, progress, cosine=True)  # photographs


def _read_stack(src: _Source, json_name: str, encoding: str | None, progress: bool) -> Btf:
    label = src.label(json_name)
    try:
        spec = json.loads(src.text(json_name))
    except json.JSONDecodeError as exc:
        raise FormatError(f"{label}: not valid JSON ({exc})") from None
    if not isinstance(spec, dict):
        raise FormatError(f"{label}: the stack description must be a JSON object")
    if spec.get("format", _STACK_FORMAT) != _STACK_FORMAT or spec.get("version", 1) != 1:
        raise FormatError(f"{label}: field 'format'/'version' is not {_STACK_FORMAT!r} version 1")
    images = spec.get("images")
    if not isinstance(images, list) or not images or not all(isinstance(i, str) for i in images):
        raise FormatError(f"{label}: field 'images' must be a non-empty list of file names")
    base = PurePosixPath(json_name).parent
    names = [str(base / i) if str(base) != "." else i for i in images]
    try:
        samp = spec.get("sampling")
        if isinstance(samp, str):
            from ..sampling import preset

            sampling = preset(samp)
        elif isinstance(samp, dict):
            sampling = Sampling.from_dict(samp)
        elif "light" in spec and "view" in spec:
            sampling = Sampling(spec["light"], spec["view"], grid=spec.get("grid"), name="stack")
        else:
            raise FormatError(f"{label}: needs a field 'sampling' (preset name or description) or 'light'/'view'")
    except LinbtfError as exc:
        if isinstance(exc, FormatError):
            raise
        raise FormatError(f"{label}: field 'sampling': {exc}") from None
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{label}: field 'sampling'/'light'/'view' is malformed ({exc})") from None
    if len(names) != sampling.n:
        raise FormatError(
            f"{label}: field 'images' lists {len(names)} files but the sampling has {sampling.n} angle pairs"
        )
    enc = encoding or spec.get("encoding", DEFAULT_ENCODING)
    mask = None
    if spec.get("mask") is not None:
        if not isinstance(spec["mask"], str):
            raise FormatError(f"{label}: field 'mask' must be a file name")
        mname = str(base / spec["mask"]) if str(base) != "." else spec["mask"]
        m_rgb, _, _ = src.image(mname, "linear")
        mask = (m_rgb > 0).any(axis=2)
        if not mask.any():
            raise FormatError(f"{src.label(mname)}: field 'mask': the mask selects no pixel")
    cosine = spec.get("cosine_in_data", True)
    if not isinstance(cosine, bool):
        raise FormatError(f"{label}: field 'cosine_in_data' must be true or false, got {cosine!r}")
    return _assemble(src, names, sampling, enc, mask, progress, cosine=cosine)


def _assemble(
    src: _Source, names: list[str], sampling: Sampling, encoding: str, mask, progress: bool, *, cosine: bool
) -> Btf:
    from tqdm.auto import tqdm

    first, sat0, enc = src.image(names[0], encoding)
    shape = first.shape[:2]
    if mask is not None and mask.shape != shape:
        raise FormatError(
            f"{src.path}: the mask is {mask.shape[1]} x {mask.shape[0]} but the images are {shape[1]} x {shape[0]}"
        )
    pixels = np.flatnonzero(mask.reshape(-1)) if mask is not None else None
    m = pixels.size if pixels is not None else shape[0] * shape[1]
    data = np.empty((3, len(names), m), dtype=np.float32)
    saturated = np.empty((len(names), m), dtype=bool)
    encodings = set()
    for i, name in enumerate(tqdm(names, desc="images", unit="image", disable=not progress)):
        rgb, sat, e = (first, sat0, enc) if i == 0 else src.image(name, encoding)
        if rgb.shape[:2] != shape:
            raise FormatError(
                f"{src.label(name)}: image size {rgb.shape[1]} x {rgb.shape[0]} differs from "
                f"{src.label(names[0])}'s {shape[1]} x {shape[0]}"
            )
        flat, sflat = rgb.reshape(-1, 3), sat.reshape(-1)
        if pixels is not None:
            flat, sflat = flat[pixels], sflat[pixels]
        data[:, i, :] = flat.T
        saturated[i] = sflat
        encodings.add(e)
    meta = {
        "source": str(src.path),
        "images": names,
        "encoding": ",".join(sorted(encodings)),
        "saturated": saturated,
        "saturated_count": int(saturated.sum()),
        "image_shape": list(shape),
        "cosine_in_data": cosine,
    }
    if pixels is not None:
        meta.update(mask=mask, pixels=pixels.astype(np.int64), masked=True)
    btf_shape = (1, m) if pixels is not None else shape
    return Btf(data, sampling, btf_shape, color_model="rgb", name=src.path.stem, meta=meta)
