"""Where a BTF's columns lie in the image they came from.

A BTF read from photographs through a mask keeps only the object's pixels as
columns (spatial shape ``(1, m)``) and records where they came from:
``meta["image_shape"] = (H, W)`` and ``meta["pixels"]``, the flat image index
``x + W * y`` of every column (:func:`linbtf.io.load_psm`,
:func:`linbtf.io.import_photographs`). A fitted model carries the same
``meta``. Everything that draws per-texel values (exported textures, error
maps) puts them back into that image with :func:`to_image`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError

__all__ = ["image_layout", "to_image", "LAYOUT_KEYS", "layout_meta", "column_at", "pixel_of"]

#: The ``meta`` entries that say where the columns lie in their image (and how it was captured):
#: what a file derived from the data (a capture simulated from it, its demultiplexed images) keeps.
LAYOUT_KEYS = ("pixels", "image_shape", "masked", "layout", "frame")


def layout_meta(meta) -> dict:
    """The :data:`LAYOUT_KEYS` entries of ``meta`` (a BTF's or model's), to carry into what is made of it."""
    meta = meta or {}
    return {k: meta[k] for k in LAYOUT_KEYS if k in meta}


def image_layout(obj) -> tuple[tuple[int, int], np.ndarray | None]:
    """The image a BTF's or model's columns belong to.

    Parameters
    ----------
    obj : Btf or LinearModel
        Anything with ``shape`` (h, w) and ``meta``.

    Returns
    -------
    image_shape : (H, W)
        The spatial shape, or the source image's for masked data.
    pixels : ndarray of int64, shape (m,), or None
        Flat image index of each column (None: the columns are the image,
        row-major).

    Raises
    ------
    ShapeError
        Masked metadata that disagrees with the column count.
    """
    h, w = obj.shape
    meta = getattr(obj, "meta", {}) or {}
    pixels = meta.get("pixels")
    image_shape = meta.get("image_shape")
    if pixels is None or image_shape is None:
        return (h, w), None
    pixels = np.asarray(pixels, dtype=np.int64).reshape(-1)
    H, W = (int(v) for v in image_shape)
    if pixels.size == h * w and (pixels.size == H * W and np.array_equal(pixels, np.arange(H * W))):
        return (H, W), None
    if pixels.size != h * w or pixels.size and (pixels.min() < 0 or pixels.max() >= H * W):
        raise ShapeError(
            f"{getattr(obj, 'name', 'data')}: meta 'pixels' ({pixels.size} entries) does not map "
            f"its {h * w} columns into the {W} x {H} image"
        )
    return (H, W), pixels


def to_image(values, obj, *, fill: float = 0.0) -> np.ndarray:
    """Per-column values laid out in the source image.

    Parameters
    ----------
    values : array_like, shape (m, ...)
        One entry (scalar or vector) per column of ``obj``.
    obj : Btf or LinearModel
    fill : float
        Value of the image pixels that are not columns (outside the mask).

    Returns
    -------
    ndarray, shape (H, W, ...)
    """
    values = np.asarray(values)
    (H, W), pixels = image_layout(obj)
    if pixels is None:
        h, w = obj.shape
        return values.reshape((h, w) + values.shape[1:])
    out = np.full((H * W,) + values.shape[1:], fill, dtype=np.result_type(values.dtype, np.float32))
    out[pixels] = values
    return out.reshape((H, W) + values.shape[1:])


def column_at(obj, x: int, y: int) -> int:
    """The column of ``obj`` at pixel ``(x, y)`` of its image (:func:`image_layout`).

    Raises
    ------
    ShapeError
        A pixel outside the image, or outside the mask of masked photographs.
    """
    (H, W), pixels = image_layout(obj)
    name = getattr(obj, "name", "data")
    if not (0 <= x < W and 0 <= y < H):
        raise ShapeError(f"pixel ({x}, {y}) outside the {W} x {H} image of {name!r}")
    flat = int(x) + W * int(y)
    if pixels is None:
        return flat
    hit = np.flatnonzero(pixels == flat)
    if hit.size == 0:
        raise ShapeError(f"pixel ({x}, {y}) of {name!r} lies outside its mask (not measured)")
    return int(hit[0])


def pixel_of(obj, column: int) -> tuple[int, int]:
    """The pixel ``(x, y)`` of its image that column ``column`` of ``obj`` holds (:func:`image_layout`)."""
    (H, W), pixels = image_layout(obj)
    flat = int(column) if pixels is None else int(pixels[int(column)])
    return flat % W, flat // W
