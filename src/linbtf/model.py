"""Fitted linear models of one BTF: B ~ U S V^T per colour channel.

:func:`fit` turns a :class:`~linbtf.btf.Btf` into a :class:`LinearModel`: for
every channel (by default after conversion to the paper's colour space,
log Y and chroma) a truncated SVD ``B_c ~ U_c diag(S_c) V_c^T`` with U (n x k)
the eigen-ABRDFs and V (m x k) the per-texel weights (den Brok et al. 2015,
section 3.1; docs/architecture.md section 1).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from .btf import Btf
from .color import COLOR_MODELS
from .errors import MissingSpectrumError, RankError, ShapeError
from .linalg import frobenius_norm2, psnr, rank_for_error, relative_error, row_errors, truncated_svd
from .rng import DEFAULT_SEED
from .sampling import Sampling

__all__ = [
    "SMOOTH_CHOICE",
    "FIT_META",
    "inherited_meta",
    "ChannelModel",
    "LinearModel",
    "channel_ranks",
    "check_fit_ranks",
    "RankSpec",
    "rank_label",
    "rank_value",
    "fit",
    "change_color_model",
    "color_model_change",
    "LINEAR_COLOR_CHANGES",
    "COLOR_CHANGE_HOW",
]


@dataclass(eq=False)
class ChannelModel:
    """The rank-k model of one channel matrix: ``B ~ U diag(S) V^T``.

    Parameters
    ----------
    U : ndarray, shape (n, k), float32
        Orthonormal basis (eigen-ABRDFs), one column per component.
    S : ndarray, shape (k,), float32
        Singular values, descending.
    V : ndarray, shape (m, k), float32
        Orthonormal right factor: the texels' weights.
    norm2 : float
        ``||B||_F^2`` of the fitted matrix (float64), for errors without the data.
    spectrum : ndarray, shape (r,), optional
        Every singular value known at fit time (all of them for an exact fit).
    """

    U: np.ndarray
    S: np.ndarray
    V: np.ndarray
    _: KW_ONLY
    norm2: float = float("nan")
    spectrum: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.U = np.ascontiguousarray(self.U, dtype=np.float32)
        self.S = np.ascontiguousarray(self.S, dtype=np.float32)
        self.V = np.ascontiguousarray(self.V, dtype=np.float32)
        k = self.S.shape[0] if self.S.ndim == 1 else -1
        if self.U.ndim != 2 or self.V.ndim != 2 or self.U.shape[1] != k or self.V.shape[1] != k:
            raise ShapeError(
                f"inconsistent factors: U {self.U.shape}, S {self.S.shape}, V {self.V.shape} "
                "(expected U (n, k), S (k,), V (m, k))"
            )
        if self.spectrum is not None:
            self.spectrum = np.asarray(self.spectrum, dtype=np.float64)

    @property
    def rank(self) -> int:
        return self.S.shape[0]

    @property
    def X(self) -> np.ndarray:
        """The coefficients ``X = diag(S) V^T``, shape (k, m): B ~ U X."""
        return self.S[:, None] * self.V.T

    def reconstruct(self) -> np.ndarray:
        """``U diag(S) V^T`` as an (n, m) float32 matrix."""
        return (self.U * self.S) @ self.V.T

    def relative_error(self, B: np.ndarray | None = None) -> float:
        """Relative Frobenius error ``||B - U S V^T|| / ||B||``.

        Parameters
        ----------
        B : ndarray, shape (n, m), optional
            The data. Without it the error follows from the stored spectrum by
            Eckart-Young (exact fits only).
        """
        if B is not None:
            return relative_error(B, self.U, self.S, self.V)
        curve = self.error_curve()
        return float(curve[self.rank])

    def error_curve(self) -> np.ndarray:
        """Relative error of the truncated SVD of every rank 0..r, from the spectrum.

        Returns
        -------
        ndarray, shape (r + 1,)
            Entry k is ``sqrt(sum_{i>k} s_i^2) / ||B||`` (Eckart-Young). For a
            fast fit that knows only its leading r values, r + 1 entries from
            ``||B||^2 - sum_{i<=k} s_i^2``, exact because U S V^T = U U^T B.
        """
        if self.spectrum is None or not np.isfinite(self.norm2):
            raise MissingSpectrumError("this model has no stored spectrum; pass the data to relative_error(B)")
        s2 = self.spectrum.astype(np.float64) ** 2
        if s2.size == min(self.U.shape[0], self.V.shape[0]):
            # The whole spectrum: tail sums from the small end avoid cancellation.
            tail = np.concatenate([np.cumsum(s2[::-1])[::-1], [0.0]])
        else:
            # Leading values only (fast backends): what they leave is ||B||^2 - their sum.
            tail = np.maximum(self.norm2 - np.concatenate([[0.0], np.cumsum(s2)]), 0.0)
        return np.sqrt(tail / self.norm2)

    def rank_for_error(self, target: float) -> int:
        """Smallest rank whose error is <= ``target`` (-1 if the spectrum cannot reach it)."""
        if self.spectrum is None:
            raise MissingSpectrumError("this model has no stored spectrum")
        return rank_for_error(self.spectrum, self.norm2, target)

    def truncate(self, k: int) -> ChannelModel:
        """The leading ``k`` components (Eckart-Young: again the best rank-k model)."""
        if not 1 <= k <= self.rank:
            raise ShapeError(f"cannot truncate a rank-{self.rank} model to rank {k}")
        return ChannelModel(self.U[:, :k], self.S[:k], self.V[:, :k], norm2=self.norm2, spectrum=self.spectrum)


#: The key of ``LinearModel.meta`` under which the smoothers of the continuous angular model that a
#: fit's data chose are recorded (:func:`linbtf.render.record_smooth_choice`; one-view data), read by
#: :func:`linbtf.render.smooth_interpolator`.
SMOOTH_CHOICE = "smooth_choice"

#: The entries of ``meta`` that a fit writes of its own: how it was computed and what its data chose.
#: A model made anew (a fit of data whose meta carries an earlier fit's, a change of colour model, an
#: out-of-core fit of a store) does not inherit them (:func:`inherited_meta`).
FIT_META = ("method", "rank", SMOOTH_CHOICE)


def inherited_meta(meta: Mapping[str, Any] | None) -> dict[str, Any]:
    """``meta`` without the :data:`FIT_META` entries: what a new model keeps of its source's."""
    return {k: v for k, v in (meta or {}).items() if k not in FIT_META}


#: A rank as every reader of a model takes it: None (each channel's own), an int (each channel at
#: most that), one per channel in channel order, or a dict by channel (:func:`channel_ranks`).
RankSpec = int | Sequence[int] | np.ndarray | Mapping[str, int] | None


def channel_ranks(ranks: Mapping[str, int], rank: RankSpec = None, *, what: str = "the model") -> dict[str, int]:
    """Components each channel uses when asked for ``rank``: the one rule of every reader of a model.

    Parameters
    ----------
    ranks : dict[str, int]
        The channels' own ranks, in channel order (:attr:`LinearModel.ranks`; a ``.btf``
        file's components).
    rank : None, int, sequence of int or dict[str, int]
        ``None``: every channel at its own rank (a per-channel model such as 21/1/1 stays
        as it is). An int ``k``: every channel at ``min(k, its rank)``, ``1 <= k <=`` the
        largest rank. A sequence (one per channel, in channel order) or a dict (channels
        not named keep their rank): each channel at its own, ``1 <= k_c <=`` its rank.
    what : str
        Names the owner in the error.

    Returns
    -------
    dict[str, int]

    Raises
    ------
    RankError
        A rank below 1 or beyond what a channel holds, or a count that does not match the channels.

    Examples
    --------
    >>> channel_ranks({"logY": 21, "U/Y": 1, "V/Y": 1}, 9)
    {'logY': 9, 'U/Y': 1, 'V/Y': 1}
    >>> channel_ranks({"R": 8, "G": 8, "B": 8}, [8, 2, 2])
    {'R': 8, 'G': 2, 'B': 2}
    """
    ranks = {ch: int(k) for ch, k in ranks.items()}
    label = rank_label(ranks)
    if rank is None:
        return ranks
    if isinstance(rank, Mapping):
        unknown = set(rank) - set(ranks)
        if unknown:
            raise RankError(f"ranks name channels {sorted(unknown)} that {what} does not have ({', '.join(ranks)})")
        want = {ch: rank.get(ch, k) for ch, k in ranks.items()}
    elif isinstance(rank, (list, tuple, np.ndarray)):
        if len(rank) != len(ranks):
            raise RankError(
                f"{len(rank)} ranks ({'/'.join(str(k) for k in rank)}) for the {len(ranks)} channels of {what} "
                f"({', '.join(ranks)})"
            )
        want = dict(zip(ranks, rank))
    else:
        top = max(ranks.values())
        if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 1 <= rank <= top:
            raise RankError(f"rank must be an integer in [1, {top}] ({what} has rank {label}), got {rank!r}")
        return {ch: min(int(rank), k) for ch, k in ranks.items()}
    for ch, k in want.items():
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= ranks[ch]:
            raise RankError(
                f"rank of channel {ch} must be an integer in [1, {ranks[ch]}] ({what} has rank {label}), got {k!r}"
            )
    return {ch: int(k) for ch, k in want.items()}


def check_fit_ranks(
    rank: RankSpec,
    *,
    color_model: str = "ubo2014",
    channel: str | int | None = None,
    option: str = "rank",
    channel_option: str = "channel",
) -> None:
    """Refuse, before a fit runs, a per-channel ``rank`` that does not name one rank per channel it fits.

    A fit is cut per channel after it ran (:meth:`LinearModel.truncate`); this check spares the wait
    for a rank it would refuse. ``color_model="auto"`` chooses among models of three channels each;
    ``option`` and ``channel_option`` name the arguments in the message (the CLI's ``--rank``).

    Raises
    ------
    RankError
        A per-channel rank with ``channel`` (one channel fitted), or of another count than the
        colour model's channels.
    """
    if not isinstance(rank, (tuple, list)):
        return
    if channel is not None:
        raise RankError(f"{option} {rank_label(rank)}: one rank per channel, but {channel_option} fits {channel} alone")
    names = COLOR_MODELS["ubo2014" if color_model == "auto" else color_model]
    if len(rank) != len(names):
        raise RankError(
            f"{option} {rank_label(rank)}: {len(rank)} ranks for the {len(names)} channels of {color_model} "
            f"({', '.join(names)})"
        )


def rank_value(ranks: Mapping[str, int] | Sequence[int]) -> int | list[int]:
    """Channel ranks as files and ``--json`` report them: one int where every channel has it, else
    one per channel in channel order (21/1/1: ``[21, 1, 1]``)."""
    values = [int(k) for k in (ranks.values() if isinstance(ranks, Mapping) else ranks)]
    return values[0] if len(set(values)) == 1 else values


def rank_label(ranks: int | Sequence[int] | Mapping[str, int]) -> str:
    """``"21"`` where every channel has 21 components, ``"21/1/1"`` (channel order) where they differ.

    ``ranks``: an int, a sequence (channel order) or a dict of channel ranks.
    """
    value = int(ranks) if isinstance(ranks, (int, np.integer)) else rank_value(ranks)
    return str(value) if isinstance(value, int) else "/".join(str(k) for k in value)


@dataclass(eq=False)
class LinearModel:
    """A fitted BTF: one :class:`ChannelModel` per channel.

    Parameters
    ----------
    channels : dict[str, ChannelModel]
        Models by channel name, in channel order.
    sampling : Sampling
    shape : (int, int)
        Spatial size (h, w).
    color_model : str
        Colour model the channels were fitted in (also when only some of its
        channels were fitted, e.g. log Y alone).
    name : str
    meta : dict

    infos : dict[str, SvdInfo or OutOfCoreInfo], optional
        What each channel's SVD did (method, passes, timings; for an
        out-of-core fit also bytes read and throughput), as
        :func:`fit` and :func:`linbtf.scale.database.fit_store` record it;
        empty for a model read from a file or built by hand. Not stored in
        files and not compared.

    Attributes
    ----------
    U, S, V : ndarray
        Shortcuts to the factors when exactly one channel was fitted.
    """

    channels: dict[str, ChannelModel]
    sampling: Sampling
    shape: tuple[int, int]
    _: KW_ONLY
    color_model: str = "ubo2014"
    name: str = "model"
    meta: dict[str, Any] = field(default_factory=dict)
    infos: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.channels:
            raise ShapeError("a model needs at least one channel")
        h, w = self.shape
        for ch, cm in self.channels.items():
            if cm.U.shape[0] != self.sampling.n or cm.V.shape[0] != h * w:
                raise ShapeError(
                    f"channel {ch!r}: U has {cm.U.shape[0]} rows for {self.sampling.n} angle pairs, "
                    f"V has {cm.V.shape[0]} rows for {h} x {w} texels"
                )

    def __getitem__(self, channel: str) -> ChannelModel:
        try:
            return self.channels[channel]
        except KeyError:
            raise ShapeError(f"no channel {channel!r} in this model; it has {tuple(self.channels)}") from None

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(self.channels)

    def _single(self) -> ChannelModel:
        if len(self.channels) != 1:
            raise ShapeError(
                f"the model has channels {self.channel_names}; pick one, e.g. model[{self.channel_names[0]!r}].U"
            )
        return next(iter(self.channels.values()))

    @property
    def U(self) -> np.ndarray:
        return self._single().U

    @property
    def S(self) -> np.ndarray:
        return self._single().S

    @property
    def V(self) -> np.ndarray:
        return self._single().V

    @property
    def ranks(self) -> dict[str, int]:
        """Each channel's number of components, in channel order."""
        return {ch: cm.rank for ch, cm in self.channels.items()}

    def channel_ranks(self, rank: RankSpec = None) -> dict[str, int]:
        """Components per channel for ``rank`` (None, an int, per channel): :func:`channel_ranks`."""
        return channel_ranks(self.ranks, rank, what=f"the model {self.name!r}")

    def __repr__(self) -> str:
        return (
            f"LinearModel(name={self.name!r}, ranks={self.ranks}, shape={self.shape}, sampling={self.sampling.name!r})"
        )

    def reconstruct(self) -> Btf:
        """The modelled BTF (float32), in the model's colour model."""
        data = np.stack([cm.reconstruct() for cm in self.channels.values()])
        full = COLOR_MODELS.get(self.color_model) == self.channel_names
        return Btf(
            data,
            self.sampling,
            self.shape,
            channels=self.channel_names,
            color_model=self.color_model if full else "custom",
            name=f"{self.name}[reconstructed]",
            meta=dict(self.meta),
        )

    def _matrices(self, btf: Btf) -> Iterable[tuple[str, ChannelModel, np.ndarray]]:
        btf = btf.in_color_model(self.color_model)
        if btf.sampling.n != self.sampling.n or btf.shape != self.shape:
            raise ShapeError(
                f"BTF {btf.name!r} ({btf.n} pairs, {btf.shape}) does not match the model "
                f"({self.sampling.n} pairs, {self.shape})"
            )
        for ch, cm in self.channels.items():
            yield ch, cm, btf.matrix(ch)

    def relative_error(self, btf: Btf | None = None) -> dict[str, float]:
        """Relative Frobenius error per channel (docs/architecture.md section 1).

        Parameters
        ----------
        btf : Btf, optional
            The reference data (converted to the model's colour model). Without
            it, the error of the fitted data follows from the stored spectra.
        """
        if btf is None:
            return {ch: cm.relative_error() for ch, cm in self.channels.items()}
        return {ch: cm.relative_error(B) for ch, cm, B in self._matrices(btf)}

    def texture_errors(self, btf: Btf) -> dict[str, np.ndarray]:
        """Relative error of every texture (row) per channel, shape (n,) each."""
        out = {}
        for ch, cm, B in self._matrices(btf):
            res, nrm = row_errors(B, cm.U, cm.S, cm.V)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[ch] = np.sqrt(res / nrm)
        return out

    def psnr(self, btf: Btf, *, per_texture: bool = False) -> dict[str, float | np.ndarray]:
        """PSNR in dB per channel; the peak is the channel's range (max - min) in ``btf``.

        Parameters
        ----------
        per_texture : bool
            Return one value per texture (shape (n,)) instead of one per channel.
        """
        out = {}
        for ch, cm, B in self._matrices(btf):
            res, _ = row_errors(B, cm.U, cm.S, cm.V)
            peak = float(B.max()) - float(B.min())
            m = B.shape[1]
            out[ch] = psnr(res / m, peak) if per_texture else float(psnr(res.sum() / (res.size * m), peak))
        return out

    def truncate(self, k: int | list[int] | tuple[int, ...] | np.ndarray | dict[str, int]) -> LinearModel:
        """Every channel cut to rank ``min(k, its rank)``, or each channel to its own rank.

        Parameters
        ----------
        k : int, or sequence of int (one per channel, in channel order), or dict
            A common rank, or per-channel ranks (e.g. ``[21, 1, 1]`` for log Y
            and the two chroma channels of the ``ubo2014`` colour model: the
            chroma of a material varies far less with angle than its
            luminance, so a fixed budget of coefficients buys more there).
            A common rank beyond every channel's keeps them all (a fit at
            ``k`` of data of lower rank); per-channel ranks are checked
            (:func:`channel_ranks`).
        """
        if isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k >= 1:
            k = min(int(k), max(self.ranks.values()))
        ranks = self.channel_ranks(k)
        chans = {ch: cm.truncate(ranks[ch]) for ch, cm in self.channels.items()}
        return LinearModel(
            chans, self.sampling, self.shape, color_model=self.color_model, name=self.name, meta=dict(self.meta)
        )

    def in_color_model(self, target: str, *, rank: int | None = None, progress: bool = False) -> LinearModel:
        """This model in the colour model ``target``: :func:`change_color_model`."""
        return change_color_model(self, target, rank=rank, progress=progress)


#: The colour changes that are linear maps of the channels (exact on the factors); the others pass
#: through the logarithm of ``ubo2014`` and are refitted.
LINEAR_COLOR_CHANGES = {("rgb", "yuv"), ("yuv", "rgb")}

#: What :func:`change_color_model` does, by :func:`color_model_change`'s answer, in the words of
#: ``meta["color_model_change"]["how"]`` (and of ``linbtf convert``).
COLOR_CHANGE_HOW = {
    "none": "unchanged",
    "exact": "exact linear transform of the factors",
    "refit": "refitted from the reconstruction (no linear map between these colour models: an approximation "
    "of the model, not of the data)",
}


def color_model_change(source: str, target: str | None) -> str:
    """How a model in ``source`` is moved to ``target``: "none", "exact" (a linear map of the channels,
    :data:`LINEAR_COLOR_CHANGES`) or "refit" (through the logarithm of ``ubo2014``)."""
    if target is None or target == source:
        return "none"
    return "exact" if (source, target) in LINEAR_COLOR_CHANGES else "refit"


def change_color_model(
    model: LinearModel, target: str, *, rank: int | None = None, progress: bool = False
) -> LinearModel:
    """A model of the same BTF in another colour model; how it was made in ``meta["color_model_change"]``.

    Between ``rgb`` and ``yuv`` the change is linear: channel i of the target
    is ``B'_i = sum_c M_ic B_c = [U_1 .. U_C] diag(M_i1 S_1, .., M_iC S_C)
    [V_1 .. V_C]^T``, whose SVD follows exactly from the QR factors of the
    stacked ``U`` and ``V`` (K = sum of the ranks columns) and the SVD of a
    K x K core. The result reconstructs ``M`` applied to this model's
    reconstruction to rounding, at rank up to K (``rank`` truncates it, which
    is then the best rank-``rank`` model of that matrix, Eckart-Young). To or
    from ``ubo2014`` (log Y and chroma ratios) no linear map exists: the
    reconstruction is converted (negative linear radiance it decodes to
    floored at 0, counted in ``meta["color_model_change"]["floored_negative_values"]``)
    and refitted at ``rank`` (default: this model's largest rank); it is an
    approximation of the approximation, and the meta says so.

    Parameters
    ----------
    model : LinearModel
        Every channel of its colour model fitted (``rgb``, ``yuv`` or ``ubo2014``).
    target : {"rgb", "yuv", "ubo2014"}
    rank : int, optional
        Components per channel of the result.
    progress : bool
        Progress bar of a refit.

    Returns
    -------
    LinearModel

    Raises
    ------
    ColorError
        An unknown colour model, or a model with only some of its channels.
    RankError
        ``rank`` not a positive integer.
    """
    from .errors import ColorError, RankError

    source = model.color_model
    if target not in COLOR_MODELS or source not in COLOR_MODELS:
        raise ColorError(f"cannot change the colour model {source!r} to {target!r}; known: {sorted(COLOR_MODELS)}")
    if model.channel_names != COLOR_MODELS[source]:
        raise ColorError(
            f"model {model.name!r} holds channels {', '.join(model.channel_names)} of {source!r}, "
            f"not all of {', '.join(COLOR_MODELS[source])}: another colour model needs them all"
        )
    if rank is not None and (isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or rank < 1):
        raise RankError(f"rank {rank!r}: a positive integer")
    if target == source:
        return model if rank is None else model.truncate(rank)
    n, m = model.sampling.n, model.shape[0] * model.shape[1]
    how = color_model_change(source, target)
    change: dict[str, Any] = {"from": source, "to": target, "how": COLOR_CHANGE_HOW[how]}
    # The old channels' fit, and its smoother record (chosen in the old colour space), are not the new model's.
    meta = inherited_meta(model.meta)
    if how == "exact":
        from .color import RGB_TO_YUV, YUV_TO_RGB

        M = RGB_TO_YUV if target == "yuv" else YUV_TO_RGB
        parts = list(model.channels.values())
        Qu, Ru = np.linalg.qr(np.hstack([cm.U for cm in parts]).astype(np.float64))
        Qv, Rv = np.linalg.qr(np.hstack([cm.V for cm in parts]).astype(np.float64))
        K = Ru.shape[1]
        keep = min(K, n, m) if rank is None else min(rank, K, n, m)
        channels = {}
        for i, ch in enumerate(COLOR_MODELS[target]):
            d = np.concatenate([M[i, c] * cm.S.astype(np.float64) for c, cm in enumerate(parts)])
            W, s, Zt = np.linalg.svd((Ru * d) @ Rv.T)
            channels[ch] = ChannelModel(Qu @ W[:, :keep], s[:keep], Qv @ Zt[:keep].T)
        change.update(rank=keep)
    else:
        btf, floored = model.reconstruct().floor_negative_radiance()
        k = rank if rank is not None else max(model.ranks.values())
        k = min(k, n, m)
        refit = fit(btf, k, color_model=target, method="exact" if k >= min(n, m) else "auto", progress=progress)
        channels = refit.channels
        meta.update({key: refit.meta[key] for key in ("method", "rank") if key in refit.meta})
        change.update(rank=k, floored_negative_values=floored)
    meta["color_model_change"] = change
    return LinearModel(channels, model.sampling, model.shape, color_model=target, name=model.name, meta=meta)


def fit(
    btf: Btf,
    rank: int,
    channel: str | int | None = None,
    *,
    color_model: str = "ubo2014",
    method: str = "auto",
    rng: np.random.Generator | np.random.SeedSequence | int | None = DEFAULT_SEED,
    progress: bool = False,
    **svd_options: Any,
) -> LinearModel:
    """Fit a rank-``rank`` linear model to every channel of a BTF.

    Parameters
    ----------
    btf : Btf
        The data; converted to ``color_model`` first unless its channels are custom.
    rank : int
        Components per channel, at most ``min(n, m)``.
    channel : str or int, optional
        Fit only this channel (e.g. ``"logY"``, the paper's choice); default all.
    color_model : str
        Colour space of the fit; default the paper's ``"ubo2014"``
        (log Y, U/Y, V/Y).
    method : str
        Backend of :func:`linbtf.linalg.truncated_svd` (default ``auto``);
        ``exact`` also stores the whole spectrum, so that the error of every
        rank is known.
    rng : numpy.random.Generator, int or None
        Seed of the randomized methods (:func:`linbtf.rng.as_generator`;
        default 0: reproducible fits).
    **svd_options
        Passed on to :func:`linbtf.linalg.truncated_svd` (``power_iters``,
        ``oversample``, ...).
    progress : bool
        Show a progress bar over channels.

    Returns
    -------
    LinearModel
        Its ``infos`` maps each channel to the :class:`~linbtf.linalg.SvdInfo`
        of its SVD.

    Examples
    --------
    >>> import linbtf
    >>> btf = linbtf.synth.material("wood", 8, sampling=linbtf.sampling.ubo2003(), rng=1)
    >>> model = linbtf.fit(btf, 16, channel="logY")
    >>> model.U.shape
    (6561, 16)
    """
    btf = btf.in_color_model(color_model)
    names = btf.channels if channel is None else (btf.channels[btf.channel_index(channel)],)
    # The rank is checked once, by truncated_svd, on the first channel's matrix (same shape for all).
    from tqdm.auto import tqdm

    chans, infos = {}, {}
    for ch in tqdm(names, desc=f"fit {btf.name}", unit="channel", disable=not progress, leave=False):
        B = btf.matrix(ch)
        res = truncated_svd(B, rank, method=method, rng=rng, **svd_options)
        chans[ch] = ChannelModel(res.U, res.S, res.V, norm2=frobenius_norm2(B), spectrum=res.spectrum)
        infos[ch] = res.info
    # The data's meta may carry an earlier fit's entries (a reconstruction's); the workflows record this
    # fit's smoother (linbtf.render.record_smooth_choice), which needs the rendering layer.
    meta = inherited_meta(btf.meta)
    return LinearModel(
        chans,
        btf.sampling,
        btf.shape,
        color_model=btf.color_model,
        name=btf.name,
        meta={**meta, "method": {ch: i.method for ch, i in infos.items()}, "rank": int(rank)},
        infos=infos,
    )
