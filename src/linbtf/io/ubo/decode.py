"""Decoding a ``.btf`` file's factors: stored values, colour, and the views of a BTF they give.

:class:`Decoders` is the half of :class:`~.handle.UboFile` that turns the
factors (:meth:`~.handle.UboFile.factors`) into values: the stored channels
``U[rows] @ SxV[cols].T`` (:meth:`Decoders.stored`), in the asked colour
representation (linbtf's own models through :func:`linbtf.color.convert`, the
format's other ids through :func:`linbtf.color.decode_ubo_rgb`), as one
texture, one ABRDF, a crop, column blocks, a whole :class:`~linbtf.btf.Btf`,
or, without expanding anything, a :class:`~linbtf.model.LinearModel`
(:func:`orthonormal_model`).

References
----------
.. [1] docs/ubo2014-format.md, sections 5-7.
.. [2] den Brok, Weinmann, Klein, "Linear models for material BTFs and possible
   applications", MAM 2015 (the per-channel factorisation, section 3.1).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from ... import color
from ...btf import Btf
from ...errors import ArgumentError, ColorError, FormatError, NonFiniteError, ShapeError
from ...linalg.kernels import small_svd, top_eigh
from ...model import ChannelModel, LinearModel
from . import layout
from .layout import COLOR_MODEL_IDS, F32_MAX

__all__ = ["Decoders", "orthonormal_model"]


class Decoders:
    """The decoding methods of :class:`~.handle.UboFile` (a mixin: it uses the handle's header fields,
    :meth:`~.handle.UboFile.factors` and its colour model properties)."""

    def stored(self, rows=None, cols=None) -> np.ndarray:
        """Stored channel values ``U[rows] @ SxV[cols].T`` of every channel, shape (C, r, q), float32.

        FMF files with reduced dynamic range are expanded here
        (``exp(v) - eps``, format note section 6), so that the result is in
        the stored colour model in every case.
        """
        rows = slice(None) if rows is None else np.asarray(rows, dtype=np.int64).reshape(-1)
        cols = slice(None) if cols is None else cols
        data = None
        with np.errstate(over="ignore", invalid="ignore"):
            for c in range(self.C):
                U, _, V = self.factors(c)
                Ur, Vc = U[rows], np.ascontiguousarray(V[cols])
                if data is None:
                    data = np.empty((self.C, Ur.shape[0], Vc.shape[0]), dtype=np.float32)
                np.matmul(Ur, Vc.T, out=data[c])  # straight into the result: no stacked copy
                del U, V, Ur, Vc  # one channel's factors in memory at a time
            if self.fmf.get("dynamic_range_reduced"):
                data = (np.exp(data.astype(np.float64)) - color.EPS).astype(np.float32)
        if not np.isfinite(data).all():
            raise FormatError(f"{self.path}: the factors' product overflows float32 (Inf) in the decoded values")
        return data

    def _finish(self, stored: np.ndarray, color_as: str) -> tuple[np.ndarray, str, tuple[str, ...] | None]:
        """Stored values (C, ...) in the requested colour representation: data, model, channel names."""
        if color_as not in ("native", "rgb", "stored"):
            raise ArgumentError(f"color must be 'native', 'rgb' or 'stored', got {color_as!r}")
        if color_as == "stored" or (color_as == "native" and (self._full_stored or not self.decodable)):
            if self._full_stored:
                return stored, self.stored_color_model, None
            return stored, "custom", self.channel_names
        if not self.decodable:
            raise ColorError(
                f"{self.path}: the stored channels {self.channel_names} cannot be decoded to RGB "
                "(the colour models need three channels of a known model)"
            )
        if self.stored_color_model is not None:
            # One home for linbtf's own models (exact inverse of the encoder): linbtf.color.
            with np.errstate(over="ignore", invalid="ignore"):
                rgb = color.convert(stored, self.stored_color_model, "rgb", axis=0)
        else:
            rgb = color.decode_ubo_rgb(
                stored, self.color_model_id, mean=self.color_mean, matrix=self.color_matrix, axis=0
            )
        if not np.isfinite(rgb).all():
            raise FormatError(
                f"{self.path}: decoding colour model {self.color_model_id} "
                f"({COLOR_MODEL_IDS[self.color_model_id]}) overflows (Inf) for these factors"
            )
        return np.asarray(rgb, dtype=np.float32), "rgb", None

    def texture(self, pair: int, *, color: str = "rgb") -> np.ndarray:
        """One angle pair's texture, shape (H, W, C), float32 (decoded to RGB by default)."""
        if not 0 <= int(pair) < self.n:
            raise ShapeError(f"{self.path}: angle pair {pair} outside [0, {self.n})")
        data, _, _ = self._finish(self.stored([int(pair)]), color)
        return np.moveaxis(data[:, 0, :].reshape(data.shape[0], *self.shape), 0, -1)

    def abrdf(self, x: int, y: int, *, color: str = "rgb") -> np.ndarray:
        """The ABRDF of texel (x, y): shape (n, C), float32 (decoded to RGB by default)."""
        h, w = self.shape
        if not (0 <= x < w and 0 <= y < h):
            raise ShapeError(f"{self.path}: texel (x={x}, y={y}) outside the {w} x {h} sample")
        data, _, _ = self._finish(self.stored(None, [x + w * y]), color)
        return data[:, :, 0].T

    def crop(self, x: int, y: int, width: int, height: int, *, color: str = "native") -> Btf:
        """The sub-rectangle ``[x, x + width) x [y, y + height)`` as a :class:`Btf`."""
        h, w = self.shape
        if width < 1 or height < 1 or x < 0 or y < 0 or x + width > w or y + height > h:
            raise ShapeError(
                f"{self.path}: crop (x={x}, y={y}, width={width}, height={height}) does not fit in the {w} x {h} sample"
            )
        cols = (np.arange(y, y + height)[:, None] * w + np.arange(x, x + width)[None, :]).reshape(-1)
        data, model, names = self._finish(self.stored(None, cols), color)
        return self._btf(data, (height, width), model, names, f"[crop {x},{y},{width},{height}]")

    def blocks(
        self, columns: int = layout.BLOCK_COLUMNS, *, color: str = "native"
    ) -> Iterator[tuple[int, int, np.ndarray]]:
        """The whole BTF in column blocks: ``(start, stop, data)`` with data (C, n, stop - start)."""
        if columns < 1:
            raise ArgumentError(f"block width must be positive, got {columns}")
        for start in range(0, self.m, columns):
            stop = min(self.m, start + columns)
            data, _, _ = self._finish(self.stored(None, slice(start, stop)), color)
            yield start, stop, data

    def to_btf(self, *, color: str = "native", max_bytes: int | None = None, progress: bool = False) -> Btf:
        """The whole BTF, decoded block by block into one float32 array.

        Parameters
        ----------
        color : {"native", "rgb", "stored"}
            ``native``: the stored channels where linbtf knows the colour
            model (ids 0, 1, 11), else decoded RGB; ``rgb``: always RGB;
            ``stored``: the stored channels (``custom`` when unknown to linbtf).
        max_bytes : int, optional
            Refuse (before allocating) if the result would exceed this.
        progress : bool
            A progress bar over blocks.
        """
        nbytes = 4 * self.C * self.n * self.m
        if max_bytes is not None and nbytes > max_bytes:
            raise ShapeError(
                f"{self.path}: the expanded BTF takes {nbytes:,} bytes (limit {max_bytes:,}); use "
                "linbtf.io.open_btf(path) for textures, ABRDFs, crops, blocks or the model"
            )
        from tqdm.auto import tqdm

        _, model, names = self._finish(self.stored([0], [0]), color)
        data = np.empty((self.C, self.n, self.m), dtype=np.float32)
        nblocks = math.ceil(self.m / layout.BLOCK_COLUMNS)
        for start, stop, block in tqdm(
            self.blocks(layout.BLOCK_COLUMNS, color=color),
            total=nblocks,
            desc="decode",
            unit="block",
            disable=not progress,
        ):
            data[:, :, start:stop] = block
        return self._btf(data, self.shape, model, names, "")

    def _btf(self, data, shape, model, names, suffix) -> Btf:
        return Btf(
            data,
            self.sampling,
            shape,
            channels=names,
            color_model=model,
            name=f"{self._stored_name()}{suffix}",
            meta=self._provenance(),
        )

    def _stored_name(self) -> str:
        """The name linbtf wrote into the file, else the file's stem."""
        return layout.linbtf_fields(self.meta.get("xml", "")).get("name") or self.path.stem

    def _provenance(self) -> dict:
        """The metadata linbtf stored (kind, seed, provenance, ...), then this file's own fields over it."""
        stored = layout.linbtf_fields(self.meta.get("xml", "")).get("meta", {})
        meta = {
            **stored,
            "source": str(self.path),
            "format": self.kind.upper(),
            "signature": self.signature,
            "ubo_color_model": self.color_model_id,
            "ubo_channels": list(self.channel_names),
            "ubo_color_mean": self.color_mean.tolist(),
            "ubo_color_matrix": self.color_matrix.tolist(),
            "ubo_meta": dict(self.meta),
        }
        if "cosine_in_data" in self.meta:  # the file's own flag (version 1 headers: excluded) over what was stored
            meta["cosine_in_data"] = bool(self.meta["cosine_in_data"])
        if self.fmf:
            meta["fmf_dynamic_range_reduced"] = bool(self.fmf["dynamic_range_reduced"])
        return meta

    def to_model(self, rank: int | None = None) -> LinearModel:
        """The stored factorisation as a :class:`LinearModel`, without expanding it.

        Each channel's ``U @ SxV.T`` is re-factored exactly into orthonormal
        ``U' S' V'^T`` (QR of both factors and the SVD of the small k x k
        product), so that the model's invariants hold whatever the file's S.
        With ``rank``, only the leading ``rank`` triplets of that SVD are
        formed (the best rank-``rank`` model of the stored one; the n x rank
        products instead of n x k, what ``render --rank`` needs).
        ``norm2`` (the original data's norm) is unknown: NaN. The channels
        are the stored ones (colour model ``rgb``/``yuv``/``ubo2014`` for ids
        0/1/11, else ``custom``, with the id in ``meta``).

        Raises
        ------
        FormatError
            FMF files with reduced dynamic range (their factors model
            ``log``-values; use :meth:`to_btf`).
        """
        if self.fmf.get("dynamic_range_reduced"):
            raise FormatError(
                f"{self.path}: the FMF factors model exp-encoded values (dynamic range reduced); "
                "a linear model of the BTF needs to_btf() and a new fit"
            )
        from ...model import channel_ranks

        # Each channel at min(rank, its own components): the rule of every reader of a model.
        ranks = channel_ranks(self.ranks, rank, what=str(self.path))
        channels = {}
        model = self.stored_color_model
        for c, name in enumerate(self.channel_names):
            U, _, SxV = self.factors(c)
            try:
                channels[name] = orthonormal_model(U, SxV, rank=ranks[name])
            except (np.linalg.LinAlgError, NonFiniteError) as exc:
                raise FormatError(
                    f"{self.path}: channel {name!r}: the factors do not form a usable model ({exc})"
                ) from None
        return LinearModel(
            channels,
            self.sampling,
            self.shape,
            color_model=model or "custom",
            name=self._stored_name(),
            meta=self._provenance(),
        )


def orthonormal_model(U: np.ndarray, SxV: np.ndarray, *, rank: int | None = None) -> ChannelModel:
    """``U @ SxV.T`` as ``U' diag(S') V'^T`` with orthonormal U', V' (exact, in float64).

    The QR factors of both tall factors (n x k and m x k, :func:`_qr`), then the SVD of the k x k core
    ``Ru Rv^T``: ``U' = Qu a``, ``V' = Qv b``. Nothing n x m is formed. With ``rank``, only the
    leading ``rank`` columns of ``a`` and ``b`` are multiplied in.
    """
    Ru, U_basis = _qr(U.astype(np.float64))
    Rv, V_basis = _qr(SxV.astype(np.float64))
    core = Ru @ Rv.T
    if not np.isfinite(core).all():
        raise NonFiniteError("U @ SxV.T overflows float64")
    leading = _leading_svd(core, rank) if rank is not None and rank <= core.shape[0] // 4 else None
    if leading is not None:
        a, s, b = leading
    else:
        a, s, bt = small_svd(core)
        b = bt.T
    if s.size and s[0] > F32_MAX:
        raise NonFiniteError(f"singular value {s[0]:.3g} beyond float32")
    r = s.size if rank is None else min(int(rank), s.size)
    return ChannelModel(U_basis(a[:, :r]), s[:r], V_basis(b[:, :r]))


def _leading_svd(core: np.ndarray, rank: int):
    """The leading ``rank`` singular triplets of a k x k ``core`` from the eigenvectors of ``core^T core``
    (a few of k: a fraction of the full SVD's time), or None where that would lose accuracy.

    Squaring the matrix squares the spread of the singular values: the triplets keep about
    ``eps64 * (s_1 / s_rank)^2`` relative accuracy, below float32's where ``s_rank >= 1e-4 s_1``; a
    smaller (or zero) ``s_rank`` takes the full SVD instead.
    """
    w, b = top_eigh(core.T @ core, rank)  # descending and >= 0, as an SVD's
    s = np.sqrt(w)
    if not s.size or not s[-1] >= 1e-4 * s[0]:
        return None
    return (core @ b) / s, s, b


#: Condition numbers (LAPACK's 1-norm estimate, an upper bound of the 2-norm one up to the estimator's
#: rare underestimates) of the column-scaled factor's Gram matrix up to which one Cholesky QR pass is
#: orthogonal to better than float32 (its loss of orthogonality is about eps64 * cond(G) = 2e-10 here,
#: against the model's float32 2^-23 = 1.2e-7), and up to which a second pass restores it (CholeskyQR2 is
#: orthogonal to rounding for cond(A)^2 = cond(G) below about 1/eps64; Yamamoto et al. 2015, with a margin
#: of 10^4). Beyond: Householder QR.
_ONE_PASS_COND = 1e6
_TWO_PASS_COND = 1e12


def _qr(A: np.ndarray):
    """R and ``apply(X) = Q @ X`` of the thin QR ``A = Q R`` of a tall float64 ``A`` (n x k).

    By Cholesky QR of the column-scaled factor: its Gram matrix, Cholesky factor and inverse are k x k,
    so the n x k work is matrix products, which run at BLAS-3 speed where Householder QR does not. A
    well-conditioned factor (every factor a fit wrote: the columns of an SVD's U and V) needs one pass
    and two products (the Gram matrix, and ``apply``, which multiplies Q into the k x k SVD factor
    without forming Q); a worse one a second pass; a rank-deficient or badly conditioned one
    (:data:`_TWO_PASS_COND`) goes to Householder QR (``numpy.linalg.qr``).
    """
    from scipy.linalg import lapack, solve_triangular

    k = A.shape[1]
    d = np.linalg.norm(A, axis=0)
    if k and np.all(d > 0) and np.isfinite(d).all():
        # Scaling the columns first: S x V's columns differ by the singular values (many decades), which
        # says nothing about the conditioning of the directions.
        As = A / d
        G = As.T @ As
        try:
            L1 = np.linalg.cholesky(G)
            # LAPACK's estimate of the 1-norm condition number from the Cholesky factor (O(k^2), where
            # an eigendecomposition is O(k^3)); for a symmetric G it bounds the 2-norm one from above.
            rcond, info = lapack.dpocon(L1, float(np.abs(G).sum(axis=0).max()), uplo="L")
            cond = 1.0 / rcond if info == 0 and rcond > 0 else np.inf
            if cond < _TWO_PASS_COND:
                R1inv = solve_triangular(L1.T, np.eye(k), lower=False)
                if cond < _ONE_PASS_COND:
                    return L1.T * d, lambda X: As @ (R1inv @ X)  # A = As D = Q L1^T D
                Q1 = As @ R1inv
                L2 = np.linalg.cholesky(Q1.T @ Q1)
                R2inv = solve_triangular(L2.T, np.eye(k), lower=False)
                return (L2.T @ L1.T) * d, lambda X: Q1 @ (R2inv @ X)  # A = Q1 L1^T D = Q L2^T L1^T D
        except np.linalg.LinAlgError:
            pass  # not positive definite to rounding after all: Householder copes
    Q, R = np.linalg.qr(A)
    return R, lambda X: Q @ X
