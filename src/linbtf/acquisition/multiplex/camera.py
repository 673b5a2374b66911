"""A camera simulator: photon noise, full well, read noise, black level, ADC; auto exposure and HDR brackets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import AcquisitionError, ShapeError
from ...rng import as_generator
from .demux import as_patterns, demultiplex, demultiplexed_variance

__all__ = ["Camera", "Capture", "auto_exposure", "simulate", "acquire"]


@dataclass(frozen=True, kw_only=True)
class Camera:
    """A linear camera: photons to electrons to digital numbers.

    Parameters
    ----------
    full_well : float
        Electrons a pixel holds; more saturate it.
    read_noise : float
        Gaussian read noise, electrons rms (signal independent).
    bits : int
        ADC resolution; the gain (electrons per DN) maps the full well to
        the largest code above the black level.
    black_level : int
        Offset in DN added before quantisation, so that read noise around
        zero signal is not clipped (as in real sensors) and estimates stay
        unbiased.
    flux : float
        Electrons per second collected from unit radiance (lens, quantum
        efficiency and light power in one number): an exposure t of radiance
        L gives ``flux * t * L`` electrons on average.
    shot_noise : bool
        Draw photon noise (Poisson); False gives a signal-independent camera
        (for checking the Harwit-Sloane gain).
    """

    full_well: float = 20000.0
    read_noise: float = 10.0
    bits: int = 12
    black_level: int = 64
    flux: float = 1.0e5
    shot_noise: bool = True

    def __post_init__(self):
        if not (np.isfinite(self.full_well) and self.full_well > 0):
            raise AcquisitionError(f"full_well must be positive, got {self.full_well}")
        if not (np.isfinite(self.read_noise) and self.read_noise >= 0):
            raise AcquisitionError(f"read_noise must be >= 0, got {self.read_noise}")
        if not 2 <= int(self.bits) <= 24:
            raise AcquisitionError(f"bits must lie in [2, 24], got {self.bits}")
        if not 0 <= int(self.black_level) < 2 ** int(self.bits) - 1:
            raise AcquisitionError(f"black_level {self.black_level} outside the {self.bits}-bit range")
        if not (np.isfinite(self.flux) and self.flux > 0):
            raise AcquisitionError(f"flux must be positive, got {self.flux}")

    @property
    def max_code(self) -> int:
        return 2 ** int(self.bits) - 1

    @property
    def gain(self) -> float:
        """Electrons per digital number."""
        return self.full_well / (self.max_code - int(self.black_level))

    @property
    def floor_variance(self) -> float:
        """Signal-independent noise variance, electrons^2: read noise plus quantisation (gain^2 / 12)."""
        return self.read_noise**2 + self.gain**2 / 12


@dataclass
class Capture:
    """Simulated measurements, one row per capture.

    Attributes
    ----------
    values : ndarray, shape (p, ...), float32
        Radiance estimates: black-level-corrected DN converted back to
        radiance, ``(DN - black) gain / (flux t)`` (an HDR merge for brackets;
        the mean over frames when several were averaged).
    exposure : ndarray, shape (p,) or (p, E)
        Exposure times, seconds (E per capture for a bracket).
    saturated : ndarray of bool, shape (p, ...)
        Values clipped by the full well or the ADC (for a bracket: clipped in
        every exposure).
    variance : ndarray, shape (p, ...), float32
        Noise variance of ``values`` predicted by the camera model from the
        measured values themselves (what a real pipeline can compute).
    frames : int
        Frames averaged per capture (:func:`acquire`).
    """

    values: np.ndarray
    exposure: np.ndarray
    saturated: np.ndarray
    variance: np.ndarray
    frames: int = 1

    @property
    def time(self) -> float:
        """Total exposure time, seconds, all frames (camera overheads not modelled)."""
        return float(self.frames * np.sum(self.exposure))


def _as_radiance(radiance) -> np.ndarray:
    L = np.asarray(radiance)
    if L.ndim < 1 or L.size == 0 or not np.issubdtype(L.dtype, np.number):
        raise ShapeError(f"radiance must be a non-empty numeric array (one row per capture), got {L.shape}")
    L = L.astype(np.float32, copy=False)
    if not np.isfinite(L).all():
        raise AcquisitionError("the radiance to capture holds NaN or Inf")
    if (L < 0).any():
        raise AcquisitionError("the radiance to capture is negative somewhere")
    return L


def auto_exposure(camera: Camera, radiance, *, margin: float = 0.9, max_exposure: float = np.inf) -> np.ndarray:
    """The exposure per capture that fills ``margin`` of the full well at its brightest pixel.

    As if metered from a preview of each pattern: the expected brightest
    pixel collects ``margin * full_well`` electrons, so only noise can push
    a pixel into saturation (for margin 0.9 and a 20,000-electron well the
    headroom is 2,000 electrons, about 15 standard deviations of the photon
    noise at 18,000: practically never).

    Parameters
    ----------
    camera : Camera
    radiance : array_like, shape (p, ...)
        Expected radiance of each capture.
    margin : float
        Fraction of the full well, in (0, 1].
    max_exposure : float
        Longest exposure allowed, seconds (caps all-dark captures).

    Returns
    -------
    ndarray, shape (p,)
    """
    if not 0 < margin <= 1:
        raise AcquisitionError(f"margin must lie in (0, 1], got {margin}")
    L = _as_radiance(radiance)
    peak = L.reshape(L.shape[0], -1).max(axis=1).astype(np.float64)
    with np.errstate(divide="ignore"):
        t = np.minimum(margin * camera.full_well / (camera.flux * peak), max_exposure)
    if not np.isfinite(t).all():
        dark = np.flatnonzero(~np.isfinite(t))
        raise AcquisitionError(
            f"captures {dark[:5].tolist()} are entirely dark: no exposure fills the well; pass max_exposure"
        )
    return t


def _expose(camera: Camera, L: np.ndarray, t: np.ndarray, gen: np.random.Generator):
    """One exposure of each row: (electron estimate, clipped mask)."""
    shape = (L.shape[0],) + (1,) * (L.ndim - 1)
    lam = (camera.flux * t).reshape(shape) * L.astype(np.float64)
    e = gen.poisson(lam).astype(np.float32) if camera.shot_noise else lam.astype(np.float32)
    clipped = e >= camera.full_well
    np.minimum(e, np.float32(camera.full_well), out=e)
    if camera.read_noise:
        e += np.float32(camera.read_noise) * gen.standard_normal(e.shape, dtype=np.float32)
    dn = np.rint(e / np.float32(camera.gain) + np.float32(camera.black_level))
    clipped |= dn >= camera.max_code
    np.clip(dn, 0, camera.max_code, out=dn)
    return (dn - np.float32(camera.black_level)) * np.float32(camera.gain), clipped


def simulate(camera: Camera, radiance, exposure, *, rng=0) -> Capture:
    """Capture expected radiance with a camera: one exposure, or an HDR bracket, per row.

    Parameters
    ----------
    camera : Camera
    radiance : array_like, shape (p, ...)
        Expected radiance of each capture (>= 0, finite).
    exposure : float or array_like, shape (p,) or (p, E)
        Seconds; a scalar applies to every capture. A 2-D array (p, E) is an
        HDR bracket per capture: E exposures each, merged per pixel as the
        electrons of the unclipped exposures over their summed time (the
        maximum-likelihood estimate under photon noise).
    rng : numpy.random.Generator or int
        Random state of the noise (:func:`linbtf.rng.as_generator`; default 0,
        reproducible; None draws fresh entropy).

    Returns
    -------
    Capture
    """
    gen = as_generator(rng)
    L = _as_radiance(radiance)
    p = L.shape[0]
    t = np.asarray(exposure, dtype=np.float64)
    if t.ndim == 0:
        t = np.full(p, float(t))
    if t.shape[0] != p or t.ndim > 2:
        raise ShapeError(f"exposure of shape {t.shape} does not fit {p} captures ((p,) or (p, E))")
    if not (np.isfinite(t).all() and (t > 0).all()):
        raise AcquisitionError("exposure times must be positive and finite")
    if t.ndim == 1:
        e, clipped = _expose(camera, L, t, gen)
        scale = (camera.flux * t).reshape((p,) + (1,) * (L.ndim - 1)).astype(np.float32)
        values = e / scale
        variance = (np.float32(camera.floor_variance) + np.maximum(e, 0)) / scale**2
        return Capture(values, t, clipped, variance)
    # HDR bracket: sum electrons and time over the exposures that did not clip.
    num = np.zeros(L.shape, np.float32)
    den = np.zeros(L.shape, np.float32)
    count = np.zeros(L.shape, np.float32)
    shape = (p,) + (1,) * (L.ndim - 1)
    for j in range(t.shape[1]):
        e, clipped = _expose(camera, L, t[:, j], gen)
        ok = ~clipped
        num += np.where(ok, e, 0)
        den += np.where(ok, (camera.flux * t[:, j]).reshape(shape).astype(np.float32), 0)
        count += ok
    saturated = count == 0
    # All clipped: report the shortest exposure's clipped value (flagged).
    safe = np.where(saturated, np.float32(camera.flux * t.min()), den)
    values = np.where(saturated, camera.full_well / safe, num / safe)
    variance = (count * np.float32(camera.floor_variance) + np.maximum(num, 0)) / safe**2
    return Capture(values.astype(np.float32), t, saturated, variance.astype(np.float32))


def acquire(
    camera: Camera,
    I_single,
    *,
    M=None,
    exposure="auto",
    bracket=None,
    scale: float = 1.0,
    frames: int = 1,
    margin: float = 0.9,
    rng=0,
) -> Capture:
    """Simulate an acquisition: single-light captures (M = None) or multiplexed ones (``M @ I_single``).

    Parameters
    ----------
    camera : Camera
    I_single : array_like, shape (n, ...)
        Expected image under each single light (radiance, >= 0).
    M : array_like, shape (p, n), optional
        Pattern matrix; None captures the lights one at a time.
    exposure : "auto", float or array_like of shape (p,)
        ``"auto"``: per capture, :func:`auto_exposure` (nothing saturates);
        otherwise fixed times, seconds.
    bracket : sequence of float, optional
        An HDR bracket used for every capture instead (as a light dome takes
        it): each capture is taken at all these times and merged
        (:func:`simulate`); ``exposure`` is then ignored.
    scale : float
        Factor on the exposures (below 1: under-exposed, faster, noisier):
        the knob of the time-against-error trade-off.
    frames : int
        Frames taken and averaged per capture: the way to spend more time
        than one full exposure without saturating (noise variance / frames,
        time x frames).
    margin : float
        Full-well fraction for ``"auto"``.
    rng : numpy.random.Generator or int
        Random state of the noise (:func:`linbtf.rng.as_generator`; default 0,
        reproducible; None draws fresh entropy).

    Returns
    -------
    Capture
        One row per capture; ``time`` the total exposure.
    """
    L = _as_radiance(I_single)
    if M is not None:
        Mf = as_patterns(M)
        if Mf.shape[1] != L.shape[0]:
            raise ShapeError(f"pattern matrix of shape {Mf.shape} does not fit {L.shape[0]} single-light images")
        L = (Mf.astype(np.float32) @ L.reshape(L.shape[0], -1)).reshape((Mf.shape[0],) + L.shape[1:])
    p = L.shape[0]
    if not (np.isfinite(scale) and scale > 0):
        raise AcquisitionError(f"scale must be positive, got {scale}")
    if bracket is not None:
        b = np.asarray(bracket, dtype=np.float64).reshape(-1)
        t = np.broadcast_to(b, (p, b.size))
    elif isinstance(exposure, str):
        if exposure != "auto":
            raise AcquisitionError(f"exposure must be 'auto' or times in seconds, got {exposure!r}")
        t = auto_exposure(camera, L, margin=margin)
    else:
        t = exposure
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise AcquisitionError(f"frames must be a positive integer, got {frames!r}")
    t = np.asarray(t, dtype=np.float64) * scale
    gen = as_generator(rng)
    cap = simulate(camera, L, t, rng=gen)
    if frames == 1:
        return cap
    values, variance, saturated = cap.values.astype(np.float64), cap.variance.astype(np.float64), cap.saturated
    for _ in range(frames - 1):
        nxt = simulate(camera, L, t, rng=gen)
        values += nxt.values
        variance += nxt.variance
        saturated = saturated | nxt.saturated
    # Mean of independent frames: variance of the mean = mean variance / frames.
    return Capture(
        (values / frames).astype(np.float32),
        cap.exposure,
        saturated,
        (variance / frames**2).astype(np.float32),
        int(frames),
    )


def _exposure_and_frames(scale: float) -> tuple[float, int]:
    """A time factor as (exposure factor, frames): up to 1 a shorter exposure, beyond it averaged frames."""
    if not (np.isfinite(scale) and scale > 0):
        raise AcquisitionError(f"the time factor must be positive, got {scale}")
    if scale <= 1:
        return float(scale), 1
    frames = int(round(scale))
    if frames != scale:
        raise AcquisitionError(f"time factors above 1 are whole numbers of frames, got {scale}")
    return 1.0, frames


def capture_views(
    camera: Camera, I_views, *, M=None, scale: float = 1.0, demux: bool = True, rng=0, progress: bool = False
):
    """Capture every view one light (M = None) or one pattern at a time, and demultiplex.

    Parameters
    ----------
    camera : Camera
    I_views : ndarray, shape (V, n, m)
        Expected single-light images of each of V views (n lights, m texels).
    M : ndarray, shape (n, n), optional
        Pattern matrix; None captures single lights.
    scale : float
        Time factor: up to 1 a factor on the auto exposure (1 fills the well),
        above 1 a whole number of averaged full-exposure frames.
    demux : bool
        Demultiplex (default); False returns the raw captures of the
        patterns (as a capture file keeps them).
    rng : numpy.random.Generator or int
        Random state of the noise (:func:`linbtf.rng.as_generator`; default 0).
    progress : bool

    Returns
    -------
    estimate : ndarray, shape (V, n, m), float32
        Single-light estimates (demultiplexed for M; the raw captures with
        ``demux=False``); values clipped by noise
        alone are kept (``on_saturated="ignore"``) and counted in ``saturated``.
    variance : ndarray, shape (V, n, m), float32
        Their noise variance from the camera model (of the raw captures with ``demux=False``).
    saturated : ndarray, shape (V, n, m), bool
        Clipped captures (of the patterns for M).
    exposure : ndarray, shape (V, n)
        Exposure time of each capture, seconds.
    time : float
        Total exposure time, seconds, all frames.
    """
    from tqdm.auto import tqdm

    I_views = np.asarray(I_views)
    if I_views.ndim != 3:
        raise ShapeError(f"the images to capture must be (views, lights, texels), got shape {I_views.shape}")
    gen = as_generator(rng)
    exposure_scale, frames = _exposure_and_frames(scale)
    est = np.empty(I_views.shape, np.float32)
    var = np.empty(I_views.shape, np.float32)
    sat = np.empty(I_views.shape, bool)
    expo = np.empty(I_views.shape[:2])
    total = 0.0
    for v in tqdm(range(I_views.shape[0]), desc="capture", unit="view", disable=not progress):
        cap = acquire(camera, I_views[v], M=M, scale=exposure_scale, frames=frames, rng=gen)
        total += cap.time
        sat[v], expo[v] = cap.saturated, cap.exposure
        if M is None or not demux:
            est[v], var[v] = cap.values, cap.variance
        else:
            # Auto exposure leaves only noise to clip, which biases a handful of values: kept, counted.
            est[v] = demultiplex(M, cap, on_saturated="ignore")
            var[v] = demultiplexed_variance(M, cap.variance)
    return est, var, sat, expo, total
