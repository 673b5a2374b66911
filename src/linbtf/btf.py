"""The BTF as a stack of matrices: a row per angle pair, a column per texel.

A discretised BTF B(x, w_i, w_o) is stored as one float32 matrix per colour
channel, ``data[c]`` of shape (n, m): row ``r`` is the angle pair ``r`` of the
:class:`~linbtf.sampling.Sampling` (light + nL * view, light fastest), column
``j = x + w * y`` is the texel at (x, y) of the (h, w) sample. A column is an
ABRDF, a row reshaped to (h, w) a texture (docs/architecture.md section 1; den Brok et al.
2015, Figure 2). This is the order of the UBO2014 files, so nothing is
transposed on the way in or out.

:class:`BtfLike` is what every such stack shares, in memory (:class:`Btf`),
in a Zarr store (:class:`linbtf.io.store.BtfStore`) or in a ``.btf`` file
(:class:`linbtf.io.ubo.UboFile`): n angle pairs, m texels, C named channels.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import color
from .errors import ColorError, DtypeError, NonFiniteError, ShapeError
from .sampling import Sampling, as_rows

__all__ = ["Btf", "BtfLike", "channel_position", "cosine_in_data"]


def cosine_in_data(meta: dict[str, Any]) -> bool:
    """Whether a BTF's values include the light's foreshortening cos(theta_l): ``meta["cosine_in_data"]``.

    Every source records it where it makes the data: the photograph and
    image-set importers (a photograph of a lit sample always contains it:
    True), :mod:`linbtf.synth` (True) and the ``.btf`` reader (the file's
    cosine flag). Where nothing is recorded the values are taken as measured
    radiance, which contains it (True); the ``.btf`` writer stores this as
    the file's flag and the renderer uses it.

    Parameters
    ----------
    meta : dict
        A BTF's or a model's ``meta``.

    Returns
    -------
    bool
    """
    return bool(meta.get("cosine_in_data", True)) if isinstance(meta, dict) else True


def channel_position(channels: Sequence[str], channel: int | str, label: str) -> int:
    """Position of ``channel`` (a name or a position) among ``channels``; the one lookup of every holder.

    Parameters
    ----------
    channels : sequence of str
        The channel names, in storage order (those stored, or those of the
        colour model a reader converts to).
    channel : int or str
        A position in [0, C) or a name. A bool is neither.
    label : str
        How the error message names the holder.

    Raises
    ------
    ShapeError
        A position outside [0, C) or a name that is not a channel.
    """
    channels = tuple(channels)
    if isinstance(channel, (int, np.integer)) and not isinstance(channel, (bool, np.bool_)):
        if not 0 <= channel < len(channels):
            raise ShapeError(f"{label}: channel {channel} out of range for channels {channels}")
        return int(channel)
    try:
        return channels.index(channel)
    except ValueError:
        raise ShapeError(f"{label}: no channel {channel!r}; it has {channels}") from None


class BtfLike:
    """The protocol of "n angle pairs, m texels, C channels", one implementation for every holder.

    A mixin: the class provides ``sampling`` (a
    :class:`~linbtf.sampling.Sampling` of the n angle pairs), ``shape``
    ((h, w) texels) and ``channels`` (the channel names, in storage order),
    and gets the sizes and the channel lookup below with one meaning and one
    error. ``label`` names the object in error messages.
    """

    sampling: Sampling
    shape: tuple[int, int]
    channels: tuple[str, ...]

    @property
    def n(self) -> int:
        """Number of angle pairs (rows)."""
        return self.sampling.n

    @property
    def m(self) -> int:
        """Number of texels (columns), h x w."""
        return int(self.shape[0]) * int(self.shape[1])

    @property
    def C(self) -> int:
        """Number of channels."""
        return len(self.channels)

    @property
    def height(self) -> int:
        return int(self.shape[0])

    @property
    def width(self) -> int:
        return int(self.shape[1])

    @property
    def label(self) -> str:
        """How error messages name this object."""
        return type(self).__name__

    def channel_index(self, channel: int | str) -> int:
        """Index of a channel given by name or position (:func:`channel_position`).

        Raises
        ------
        ShapeError
            A position outside [0, C) or a name that is not a channel.
        """
        return channel_position(self.channels, channel, self.label)


@dataclass(eq=False)
class Btf(BtfLike):
    """A discretised BTF: one (n, m) float32 matrix per colour channel.

    Parameters
    ----------
    data : array_like, shape (C, n, m) or (n, m)
        The matrices, channel first; converted to float32 (copied only when
        needed). A 2-D array is one channel.
    sampling : Sampling
        The n angle pairs.
    shape : (int, int)
        Spatial size (h, w) of the sample; h * w must equal m.
    channels : sequence of str, optional
        Channel names; by default those of ``color_model``. This and the
        parameters after it are keyword-only.
    color_model : str
        One of :data:`linbtf.color.COLOR_MODELS`, or ``"custom"`` for channels
        that are not a colour (then ``channels`` is required).
    name : str
        A label, e.g. ``"wood-03"``.
    meta : dict
        Free-form provenance (kind, seed, generator parameters, source file).

    Raises
    ------
    ShapeError
        When the data, sampling, spatial shape and channel names disagree.
    NonFiniteError
        When the data holds NaN or Inf.
    DtypeError
        When the data is not numeric.
    ColorError
        An unknown colour model (the type :func:`linbtf.color.convert` raises).

    Examples
    --------
    >>> import numpy as np, linbtf
    >>> s = linbtf.sampling.Sampling.tensor([[0, 0, 1.0]], [[0, 0, 1.0]])
    >>> b = linbtf.Btf(np.ones((3, 1, 6)), s, (2, 3))
    >>> b.texture(0).shape
    (2, 3, 3)
    """

    data: np.ndarray
    sampling: Sampling
    shape: tuple[int, int]
    _: KW_ONLY  # the options after the data, its sampling and its size are keywords
    # None until __post_init__ fills in the colour model's names: a tuple on every constructed Btf.
    channels: tuple[str, ...] = None  # type: ignore[assignment]
    color_model: str = "rgb"
    name: str = "btf"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim == 2:
            data = data[None]
        if data.ndim != 3:
            raise ShapeError(f"BTF data must have shape (channels, n, m) or (n, m), got {data.shape}")
        if not np.issubdtype(data.dtype, np.floating) and not np.issubdtype(data.dtype, np.integer):
            raise DtypeError(f"BTF data must be numeric, got dtype {data.dtype}")
        data = np.ascontiguousarray(data, dtype=np.float32)
        if not isinstance(self.sampling, Sampling):
            raise ShapeError(f"sampling must be a linbtf Sampling, got {type(self.sampling).__name__}")
        try:
            h, w = (int(v) for v in self.shape)
        except (TypeError, ValueError):
            raise ShapeError(f"shape must be (h, w), got {self.shape!r}") from None
        if h < 1 or w < 1:
            raise ShapeError(f"spatial shape must be positive, got {(h, w)}")
        c, n, m = data.shape
        if n != self.sampling.n:
            raise ShapeError(
                f"BTF has {n} rows but its sampling {self.sampling.name!r} has {self.sampling.n} angle pairs"
            )
        if m != h * w:
            raise ShapeError(f"BTF has {m} columns but the spatial shape {h} x {w} has {h * w} texels")
        if self.color_model != "custom" and self.color_model not in color.COLOR_MODELS:
            raise ColorError(
                f"unknown colour model {self.color_model!r}; known: {sorted(color.COLOR_MODELS)} or 'custom'"
            )
        channels = self.channels
        if channels is None:
            if self.color_model == "custom":
                raise ShapeError("a 'custom' colour model needs explicit channel names")
            channels = color.COLOR_MODELS[self.color_model]
        channels = tuple(str(ch) for ch in channels)
        if len(channels) != c:
            raise ShapeError(f"{c} channel matrices but {len(channels)} channel names {channels}")
        if len(set(channels)) != c:
            raise ShapeError(f"channel names must be unique, got {channels}")
        if self.color_model != "custom" and channels != color.COLOR_MODELS[self.color_model]:
            raise ShapeError(
                f"channels {channels} do not match colour model {self.color_model!r} "
                f"{color.COLOR_MODELS[self.color_model]}; use color_model='custom' for other channels"
            )
        _check_finite(data, channels, self.name)
        self.data = data
        self.shape = (h, w)
        self.channels = channels

    # -- sizes (n, m, C, height, width: BtfLike) ------------------------------------------------
    @property
    def label(self) -> str:
        return f"BTF {self.name!r}"

    @property
    def nbytes(self) -> int:
        return self.data.nbytes

    def __repr__(self) -> str:
        return (
            f"Btf(name={self.name!r}, n={self.n}, shape={self.shape}, channels={self.channels}, "
            f"color_model={self.color_model!r}, sampling={self.sampling.name!r})"
        )

    # -- access -------------------------------------------------------------------------------
    def matrix(self, channel: int | str) -> np.ndarray:
        """The (n, m) matrix of one channel (a view, not a copy)."""
        return self.data[self.channel_index(channel)]

    def texture(self, pair: int) -> np.ndarray:
        """The texture of one angle pair.

        Parameters
        ----------
        pair : int
            Row index into the sampling.

        Returns
        -------
        ndarray, shape (h, w, C), float32
        """
        pair = as_rows([pair], self.n)[0]
        return np.moveaxis(self.data[:, pair, :].reshape(len(self.channels), *self.shape), 0, -1)

    def abrdf(self, x: int, y: int) -> np.ndarray:
        """The ABRDF of texel (x, y): every angle pair's value.

        Returns
        -------
        ndarray, shape (n, C), float32
        """
        h, w = self.shape
        if not (0 <= x < w and 0 <= y < h):
            raise ShapeError(f"texel (x={x}, y={y}) outside the {w} x {h} sample")
        return self.data[:, :, x + w * y].T

    def crop(self, x: int, y: int, width: int, height: int) -> Btf:
        """The sub-rectangle ``[x, x + width) x [y, y + height)`` as a new BTF."""
        h, w = self.shape
        if width < 1 or height < 1 or x < 0 or y < 0 or x + width > w or y + height > h:
            raise ShapeError(
                f"crop (x={x}, y={y}, width={width}, height={height}) does not fit in the {w} x {h} sample"
            )
        cube = self.data.reshape(len(self.channels), self.n, h, w)[:, :, y : y + height, x : x + width]
        meta = dict(self.meta)
        pixels = meta.get("pixels")
        if pixels is not None and meta.get("image_shape") is not None:
            # The columns' place in the source image (linbtf.workflows.layout.image_layout): a crop of an
            # image is an image of its own; a crop of masked columns keeps its pixels' places.
            pixels = np.asarray(pixels, dtype=np.int64).reshape(-1)
            if pixels.size == h * w and np.array_equal(pixels, np.arange(h * w)):
                meta.pop("pixels")
                meta.pop("image_shape")
            elif pixels.size == h * w:
                meta["pixels"] = pixels.reshape(h, w)[y : y + height, x : x + width].reshape(-1).tolist()
        return self._replace(
            data=cube.reshape(len(self.channels), self.n, width * height),
            shape=(height, width),
            name=f"{self.name}[crop]",
            meta=meta,
        )

    def subset(self, rows: ArrayLike) -> Btf:
        """A BTF of the selected angle pairs (indices or a boolean mask)."""
        rows = as_rows(rows, self.n)
        return self._replace(data=self.data[:, rows, :], sampling=self.sampling.subset(rows))

    def select_channels(self, channels: Iterable[int | str]) -> Btf:
        """A BTF of some channels only (its colour model becomes ``custom``)."""
        idx = [self.channel_index(c) for c in channels]
        names = tuple(self.channels[i] for i in idx)
        if names == self.channels:
            return self
        return self._replace(data=self.data[idx], channels=names, color_model="custom")

    def to_color_model(self, model: str) -> Btf:
        """The same BTF in another colour model (see :func:`linbtf.color.convert`)."""
        if self.color_model == "custom":
            raise ColorError(f"BTF {self.name!r} has custom channels {self.channels}; it cannot be converted")
        if model == self.color_model:
            return self
        data = color.convert(self.data, self.color_model, model, axis=0)
        return self._replace(data=data, color_model=model, channels=None)

    def in_color_model(self, model: str) -> Btf:
        """This BTF in ``model``, as :meth:`to_color_model`, except that it stays as it is when either
        colour model is ``custom`` (channels that are not a colour are used by name, not converted).

        The one rule by which a fit, a basis and a projection pick the channel
        space of a BTF.
        """
        if model in ("custom", self.color_model) or self.color_model == "custom":
            return self
        return self.to_color_model(model)

    def floor_negative_radiance(self) -> tuple[Btf, int]:
        """This BTF with negative linear radiance set to 0, and how many values were.

        Only the channels that must be non-negative are floored: R, G, B of
        ``rgb`` and Y of ``yuv``; any other colour model is returned as it
        is. For values a model decodes to (a reconstruction, a lossy file),
        never for measurements: those are refused where a transform needs them
        non-negative.

        Returns
        -------
        Btf
            ``self`` when nothing was floored, else a copy.
        int
            The number of values floored.
        """
        if self.color_model not in ("rgb", "yuv"):
            return self, 0
        count, data = 0, self.data
        for c in range(3) if self.color_model == "rgb" else (0,):
            neg = data[c] < 0
            k = int(neg.sum())
            if k:
                if data is self.data:
                    data = data.copy()
                data[c][neg] = 0.0
                count += k
        return (self, 0) if not count else (self._replace(data=data), count)

    def _replace(self, **changes: Any) -> Btf:
        fields: dict[str, Any] = dict(
            data=self.data,
            sampling=self.sampling,
            shape=self.shape,
            channels=self.channels,
            color_model=self.color_model,
            name=self.name,
            meta=dict(self.meta),
        )
        fields.update(changes)
        return Btf(**fields)


def _check_finite(data: np.ndarray, channels: tuple[str, ...], name: str) -> None:
    """Refuse NaN/Inf, naming the first offending entry; one row block at a time to bound memory."""
    c, n, _ = data.shape
    step = max(1, (1 << 24) // max(1, data.shape[2]))
    for ci in range(c):
        for r0 in range(0, n, step):
            block = data[ci, r0 : r0 + step]
            bad = ~np.isfinite(block)
            if bad.any():
                r, col = np.argwhere(bad)[0]
                raise NonFiniteError(
                    f"BTF {name!r} holds non-finite values; first at channel {channels[ci]!r}, "
                    f"row {r0 + r}, column {col}"
                )
