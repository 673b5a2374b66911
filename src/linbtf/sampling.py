"""Bidirectional samplings: the list of (light, view) direction pairs of a BTF.

A :class:`Sampling` holds one light and one view direction per row of the BTF
matrix, as unit vectors in the sample's frame (z = surface normal, docs/architecture.md
section 1). Most devices sample a tensor product: every light for every view,
with row index ``light + nL * view`` (light fastest), the order of the UBO2014
files. Such samplings carry ``grid = (nL, nV)``; any other list of pairs is
allowed too (``grid = None``).

Presets
-------
``dome1``
    The Bonn Dome I directions of the UBO2014 database (docs/ubo2014-format.md
    section 3): ten rings, 151 directions, used for lights and views alike:
    22,801 pairs. Formerly called ``ubo2014``, which is also the name of a
    colour model; the old name still works, with a DeprecationWarning.
``ubo2003``
    The 81 directions of the UBO2003 database (Sattler, Sarlette and Klein
    2003): rings at theta = 0, 15, 30, 45, 60, 75 degrees holding 1, 6, 12, 18,
    20, 24 azimuths; 81 x 81 = 6,561 pairs.
``dome2``
    The paper's "Dome II" (den Brok et al. 2015, section 3.2; Schwartz et al.
    2014): 198 LEDs, 11 cameras, the sample turned about z 12 times, 26,136
    pairs. The exact positions are not published in the paper; linbtf places
    the LEDs on nine rings at theta = 0, 10, ..., 80 degrees holding
    1, 7, 13, 19, 24, 29, 33, 35, 37 LEDs (close to equal density on the
    hemisphere, every other ring offset by half a step), and the cameras on one
    meridian arc (phi = 0) at theta = 0, 7.5, ..., 75 degrees. Turning the
    sample by an angle a equals turning every light and camera azimuth by -a,
    so turn t (a = 30 t degrees) rotates both by -30 t degrees. Row index =
    led + 198 * (camera + 11 * turn); ``grid = (198, 132)``.

References
----------
.. [1] den Brok, Weinmann, Klein, "Linear models for material BTFs and possible
   applications", MAM 2015.
.. [2] Schwartz, Sarlette, Weinmann, Rump, Klein, "Design and implementation of
   practical bidirectional texture function measurement devices focusing on the
   developments at the University of Bonn", Sensors 14(5), 2014.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._atomic import atomic_write
from .deprecation import warn_renamed
from .errors import SamplingError

__all__ = [
    "Sampling",
    "spherical_to_cartesian",
    "cartesian_to_spherical",
    "ring_directions",
    "dome1",
    "ubo2014",
    "ubo2003",
    "dome2",
    "preset",
    "PRESETS",
    "PRESET_ALIASES",
    "as_rows",
    "load",
    "save",
]

_UNIT_TOL = 1e-6
_FORMAT = "linbtf-sampling"
_FORMAT_VERSION = 1


def spherical_to_cartesian(theta: ArrayLike, phi: ArrayLike) -> np.ndarray:
    """Unit vectors from polar angle ``theta`` and azimuth ``phi`` (radians).

    Parameters
    ----------
    theta, phi : array_like, broadcastable
        Angle from the surface normal z and azimuth from the x axis.

    Returns
    -------
    ndarray, shape (..., 3), float64
        ``(sin t cos p, sin t sin p, cos t)``.
    """
    # Broadcast first: np.stack needs equal shapes, and cos(theta) alone would keep theta's.
    theta, phi = np.broadcast_arrays(np.asarray(theta, dtype=np.float64), np.asarray(phi, dtype=np.float64))
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)


def cartesian_to_spherical(v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle and azimuth (radians) of unit vectors.

    Parameters
    ----------
    v : array_like, shape (..., 3)

    Returns
    -------
    theta : ndarray, shape (...), in [0, pi]
    phi : ndarray, shape (...), in [-pi, pi); 0 at the pole.
    """
    v = np.asarray(v, dtype=np.float64)
    theta = np.arccos(np.clip(v[..., 2], -1.0, 1.0))
    phi = np.arctan2(v[..., 1], v[..., 0])
    # arctan2 returns pi for (-x, +0); keep the documented half-open range.
    phi = np.where(phi >= np.pi, phi - 2 * np.pi, phi)
    return theta, phi


def _wrap_degrees(deg: np.ndarray) -> np.ndarray:
    """Wrap azimuths to [-180, 180)."""
    return (np.asarray(deg, dtype=np.float64) + 180.0) % 360.0 - 180.0


def ring_directions(thetas_deg: ArrayLike, counts: ArrayLike, offsets_deg: ArrayLike | None = None) -> np.ndarray:
    """Directions on rings of constant polar angle.

    Within ring ``r`` the azimuths are ``offset[r] + j * 360 / count[r]``,
    wrapped to [-180, 180) degrees (docs/ubo2014-format.md section 3).

    Parameters
    ----------
    thetas_deg : sequence of float
        Polar angle of each ring in degrees.
    counts : sequence of int
        Number of directions per ring.
    offsets_deg : sequence of float, optional
        Azimuth offset per ring in degrees (default 0).

    Returns
    -------
    ndarray, shape (sum(counts), 3), float64
        Unit vectors, ring by ring.
    """
    thetas_deg = np.asarray(thetas_deg, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.int64)
    offsets_deg = np.zeros_like(thetas_deg) if offsets_deg is None else np.asarray(offsets_deg, float)
    if not (thetas_deg.shape == counts.shape == offsets_deg.shape):
        raise SamplingError("thetas, counts and offsets must have one entry per ring")
    if np.any(counts < 1):
        raise SamplingError("every ring needs at least one direction")
    theta = np.repeat(thetas_deg, counts)
    phi = np.concatenate([_wrap_degrees(o + np.arange(c) * 360.0 / c) for o, c in zip(offsets_deg, counts)])
    return spherical_to_cartesian(np.deg2rad(theta), np.deg2rad(phi))


def _as_directions(name: str, v: ArrayLike) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SamplingError(f"{name} directions must have shape (n, 3), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise SamplingError(f"{name} directions contain NaN or Inf")
    norms = np.linalg.norm(v, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > _UNIT_TOL)
    if bad.size:
        raise SamplingError(
            f"{name} directions must be unit vectors; row {bad[0]} has norm {norms[bad[0]]:.6g} "
            f"({bad.size} rows off by more than {_UNIT_TOL})"
        )
    below = np.flatnonzero(v[:, 2] < -_UNIT_TOL)
    if below.size:
        raise SamplingError(
            f"{name} directions must lie on the upper hemisphere (z >= 0); row {below[0]} has "
            f"z = {v[below[0], 2]:.6g} ({below.size} rows below the surface)"
        )
    # Renormalise rows off by more than rounding (up to 1e-6), so downstream maths sees unit
    # vectors; rows already unit to rounding keep their exact bits (JSON round trips stay exact).
    off = np.abs(norms - 1.0) > 4 * np.finfo(np.float64).eps
    v = v.copy()
    v[off] /= norms[off, None]
    return v


@dataclass(frozen=True, eq=False)
class Sampling:
    """Light and view direction of every row of a BTF matrix.

    Parameters
    ----------
    light, view : array_like, shape (n, 3)
        Unit vectors in the sample frame (z = normal), one pair per row.
    grid : (int, int) or None
        ``(nL, nV)`` when row index = light + nL * view (light fastest);
        ``nL * nV`` must equal n. None for an arbitrary list of pairs.
    name : str
        A label (the preset's name, or ``"custom"``).

    Attributes
    ----------
    n : int
        Number of angle pairs (rows).
    light_theta, light_phi, view_theta, view_phi : ndarray, shape (n,)
        The directions in radians.
    """

    light: np.ndarray
    view: np.ndarray
    _: KW_ONLY  # the options after the directions are keywords
    grid: tuple[int, int] | None = None
    name: str = "custom"
    _cache: dict = field(default_factory=dict, repr=False, compare=False, init=False)

    def __post_init__(self) -> None:
        light = _as_directions("light", self.light)
        view = _as_directions("view", self.view)
        if light.shape[0] != view.shape[0]:
            raise SamplingError(f"light and view lists differ in length: {light.shape[0]} != {view.shape[0]}")
        if light.shape[0] == 0:
            raise SamplingError("a sampling needs at least one angle pair")
        grid: tuple[int, ...] | None = self.grid
        if grid is not None:
            grid = tuple(int(g) for g in grid)
            if len(grid) != 2 or grid[0] < 1 or grid[1] < 1 or grid[0] * grid[1] != light.shape[0]:
                raise SamplingError(f"grid {self.grid} does not describe {light.shape[0]} rows as nL x nV")
        light.setflags(write=False)
        view.setflags(write=False)
        object.__setattr__(self, "light", light)
        object.__setattr__(self, "view", view)
        object.__setattr__(self, "grid", grid)

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def tensor(cls, lights: ArrayLike, views: ArrayLike, name: str = "custom") -> Sampling:
        """Every light for every view, row = light + nL * view.

        Parameters
        ----------
        lights : array_like, shape (nL, 3)
        views : array_like, shape (nV, 3)
        """
        lights = _as_directions("light", lights)
        views = _as_directions("view", views)
        nl, nv = len(lights), len(views)
        return cls(np.tile(lights, (nv, 1)), np.repeat(views, nl, axis=0), grid=(nl, nv), name=name)

    @classmethod
    def from_angles(
        cls, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_v: ArrayLike, name: str = "custom"
    ) -> Sampling:
        """A list of pairs given as angles in radians, one entry per row."""
        return cls(spherical_to_cartesian(theta_l, phi_l), spherical_to_cartesian(theta_v, phi_v), name=name)

    # -- properties ---------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.light.shape[0]

    def __len__(self) -> int:
        return self.n

    def _angles(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        if which not in self._cache:
            self._cache[which] = cartesian_to_spherical(getattr(self, which))
        return self._cache[which]

    @property
    def light_theta(self) -> np.ndarray:
        return self._angles("light")[0]

    @property
    def light_phi(self) -> np.ndarray:
        return self._angles("light")[1]

    @property
    def view_theta(self) -> np.ndarray:
        return self._angles("view")[0]

    @property
    def view_phi(self) -> np.ndarray:
        return self._angles("view")[1]

    def row(self, light: int, view: int) -> int:
        """Row index of (light, view) on a tensor-product sampling."""
        if self.grid is None:
            raise SamplingError("row(light, view) needs a tensor-product sampling (grid set)")
        nl, nv = self.grid
        if not (0 <= light < nl and 0 <= view < nv):
            raise SamplingError(f"(light={light}, view={view}) outside the {nl} x {nv} grid")
        return light + nl * view

    def nearest(self, light: ArrayLike, view: ArrayLike) -> int:
        """Row whose (light, view) pair is closest to the given directions.

        Distance is the sum of squared chord lengths of both directions.
        """
        light = np.asarray(light, dtype=np.float64)
        view = np.asarray(view, dtype=np.float64)
        d = np.sum((self.light - light) ** 2, axis=1) + np.sum((self.view - view) ** 2, axis=1)
        return int(np.argmin(d))

    def cached(self, key: str, factory: Callable[[], Any]) -> Any:
        """A value derived from this sampling, computed once by ``factory()`` and kept.

        Samplings are immutable, so structures built from their directions (a
        triangulation, a nearest-neighbour tree) can be shared by every user.

        Parameters
        ----------
        key : str
            Names the derived value (e.g. ``"render.PairInterpolator"``).
        factory : callable
            Called without arguments on the first request.
        """
        if key not in self._cache:
            self._cache[key] = factory()
        return self._cache[key]

    def subset(self, rows: ArrayLike) -> Sampling:
        """The sampling of the selected rows (a plain list of pairs).

        Parameters
        ----------
        rows : array_like of int or bool mask, shape (n,)
        """
        rows = as_rows(rows, self.n)
        return Sampling(self.light[rows], self.view[rows], grid=None, name=f"{self.name}[subset]")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sampling):
            return NotImplemented
        return (
            self.grid == other.grid
            and self.light.shape == other.light.shape
            and np.array_equal(self.light, other.light)
            and np.array_equal(self.view, other.view)
        )

    __hash__ = None  # type: ignore[assignment]  # unhashable on purpose: mutable-content semantics; equality is by value

    def __repr__(self) -> str:
        grid = f", grid={self.grid[0]}x{self.grid[1]}" if self.grid else ""
        return f"Sampling(name={self.name!r}, n={self.n}{grid})"

    # -- serialisation ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-ready description; floats are written with full precision."""
        return {
            "format": _FORMAT,
            "version": _FORMAT_VERSION,
            "name": self.name,
            "grid": list(self.grid) if self.grid else None,
            "light": self.light.tolist(),
            "view": self.view.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Sampling:
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise SamplingError(f"not a linbtf sampling description (format != {_FORMAT!r})")
        if d.get("version") != _FORMAT_VERSION:
            raise SamplingError(f"unsupported sampling format version {d.get('version')!r}")
        for key in ("light", "view"):
            if key not in d:
                raise SamplingError(f"sampling description lacks the field {key!r}")
        return cls(d["light"], d["view"], grid=d.get("grid"), name=d.get("name", "custom"))


def as_rows(rows: ArrayLike, n: int) -> np.ndarray:
    """A row selection (indices or a boolean mask) checked against n rows, as int64 indices.

    Parameters
    ----------
    rows : array_like of int, or of bool with shape (n,)
    n : int
        The number of rows (angle pairs) selected from.

    Returns
    -------
    ndarray of int64, shape (r,)

    Raises
    ------
    SamplingError
        An empty selection, a mask of another length, non-integer indices, or
        an index outside [0, n).
    """
    rows = np.asarray(rows)
    if rows.size == 0:
        raise SamplingError("the row selection is empty")
    if rows.dtype == bool:
        if rows.shape != (n,):
            raise SamplingError(f"boolean row mask must have shape ({n},), got {rows.shape}")
        rows = np.flatnonzero(rows)
    elif not np.issubdtype(rows.dtype, np.integer):
        raise SamplingError(f"row indices must be integers, got dtype {rows.dtype}")
    rows = rows.reshape(-1).astype(np.int64)
    if rows.size == 0:
        raise SamplingError("the row selection is empty")
    if rows.min() < 0 or rows.max() >= n:
        raise SamplingError(f"row index out of range [0, {n}): {rows.min()}..{rows.max()}")
    return rows


#: Former private name of :func:`as_rows` (acquisition.sparse imports it until it uses the public one).
_as_rows = as_rows


# -- presets ------------------------------------------------------------------------------------

DOME1_RINGS: dict[str, Any] = dict(
    thetas_deg=[0, 11, 23.5, 30, 37.5, 45, 52.5, 60, 67.5, 75],
    counts=[1, 6, 12, 12, 12, 18, 18, 24, 24, 24],
    offsets_deg=[0, 15, 0, 15, 0, 0, 7.5, 0, 7.5, 0],
)
#: Former name of :data:`DOME1_RINGS`.
UBO2014_RINGS = DOME1_RINGS
UBO2003_RINGS: dict[str, Any] = dict(
    thetas_deg=[0, 15, 30, 45, 60, 75],
    counts=[1, 6, 12, 18, 20, 24],
    offsets_deg=[0, 0, 0, 0, 0, 0],
)
DOME2_LED_RINGS: dict[str, Any] = dict(
    thetas_deg=[0, 10, 20, 30, 40, 50, 60, 70, 80],
    counts=[1, 7, 13, 19, 24, 29, 33, 35, 37],
    # Every other ring offset by half its azimuth step, so LEDs of neighbouring rings interleave.
    offsets_deg=[0, 360 / 14, 0, 360 / 38, 0, 360 / 58, 0, 360 / 70, 0],
)
DOME2_CAMERA_THETAS_DEG = np.arange(11) * 7.5
DOME2_TURNS = 12


def dome1() -> Sampling:
    """The Dome I sampling of the UBO2014 database: 151 x 151 = 22,801 pairs.

    (Formerly the preset ``ubo2014``, a name the UBO2014 colour model also
    has; ``preset("ubo2014")`` still gives this sampling, with a
    DeprecationWarning.)
    """
    d = ring_directions(**DOME1_RINGS)
    return Sampling.tensor(d, d, name="dome1")


def ubo2014() -> Sampling:
    """Deprecated name of :func:`dome1` (``ubo2014`` is also a colour model)."""
    warn_renamed("linbtf.sampling.ubo2014()", "linbtf.sampling.dome1()")
    return dome1()


def ubo2003() -> Sampling:
    """The UBO2003 sampling: 81 x 81 = 6,561 pairs."""
    d = ring_directions(**UBO2003_RINGS)
    return Sampling.tensor(d, d, name="ubo2003")


def _rotate_z(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return v @ r.T


def dome2(turns: int = DOME2_TURNS) -> Sampling:
    """The paper's Dome II: 198 LEDs x 11 cameras x ``turns`` sample turns.

    Row index = led + 198 * (camera + 11 * turn). The sample turned by
    ``a = 360 / turns * turn`` degrees is modelled by turning lights and cameras
    by ``-a`` about z (see the module notes for the chosen positions).

    Parameters
    ----------
    turns : int
        Number of evenly spaced turns of the sample (the paper: 12).
    """
    if turns < 1:
        raise SamplingError("dome2 needs at least one turn")
    leds = ring_directions(**DOME2_LED_RINGS)
    cams = spherical_to_cartesian(np.deg2rad(DOME2_CAMERA_THETAS_DEG), 0.0)
    light_rows, view_rows = [], []
    for t in range(turns):
        a = -2 * np.pi * t / turns
        rl, rc = _rotate_z(leds, a), _rotate_z(cams, a)
        light_rows.append(np.tile(rl, (len(cams), 1)))
        view_rows.append(np.repeat(rc, len(leds), axis=0))
    return Sampling(
        np.concatenate(light_rows),
        np.concatenate(view_rows),
        grid=(len(leds), len(cams) * turns),
        name="dome2" if turns == DOME2_TURNS else f"dome2-{turns}turns",
    )


PRESETS = {"dome1": dome1, "ubo2003": ubo2003, "dome2": dome2}
#: Former preset names, still accepted by :func:`preset` and :func:`load` with a DeprecationWarning.
PRESET_ALIASES = {"ubo2014": "dome1"}


def preset(name: str) -> Sampling:
    """A preset sampling by name: one of ``PRESETS`` (``dome1``, ``ubo2003``, ``dome2``).

    A former name of :data:`PRESET_ALIASES` (``ubo2014``) gives its preset
    with a DeprecationWarning.

    Raises
    ------
    SamplingError
        An unknown name.
    """
    if name in PRESET_ALIASES:
        warn_renamed(f"the sampling preset {name!r}", repr(PRESET_ALIASES[name]))
        name = PRESET_ALIASES[name]
    try:
        return PRESETS[name]()
    except KeyError:
        raise SamplingError(f"unknown sampling preset {name!r}; choose one of {sorted(PRESETS)}") from None


def save(sampling: Sampling, path: str | os.PathLike) -> None:
    """Write a sampling as JSON (atomically)."""
    with atomic_write(path, "w") as fh:
        json.dump(sampling.to_dict(), fh)


def load(path: str | os.PathLike) -> Sampling:
    """Read a sampling written by :func:`save`, or a preset if ``path`` names one."""
    if (str(path) in PRESETS or str(path) in PRESET_ALIASES) and not Path(path).exists():
        return preset(str(path))
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
    except json.JSONDecodeError as exc:
        raise SamplingError(f"{path}: not valid JSON ({exc})") from None
    except UnicodeDecodeError:
        raise SamplingError(
            f"{path}: not a sampling JSON (binary content; a BTF file's sampling: linbtf info FILE)"
        ) from None
    except IsADirectoryError:
        raise SamplingError(f"{path}: a folder, not a sampling JSON") from None
    if not isinstance(d, dict):
        raise SamplingError(f"{path}: a sampling JSON holds an object, not {type(d).__name__}")
    try:
        return Sampling.from_dict(d)
    except SamplingError as exc:
        raise SamplingError(f"{path}: {exc}") from None
