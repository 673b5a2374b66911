"""Procedural material surfaces: height field, albedo, roughness and specular colour.

Each kind draws its parameters from the seeded generator, so materials of one
kind differ from each other, and builds its fields from tileable noise
(:mod:`linbtf.synth.noise`). Heights are in texel units (a height of 1 equals
one texel spacing), so relief, shadows and parallax keep their proportions at
any tile size; feature sizes are in texels too, so a larger tile shows more of
the same material rather than a magnified one.

What makes them as hard as measured materials (issue 17): every kind mixes
several pigments whose chromaticities are not on one line, its specular colour
differs from its diffuse one (white dielectric highlights, tinted metals),
cavities are tinted by one bounce off the neighbouring material
(``interreflection``), and relief finer than a texel is integrated over each
texel's footprint (:func:`footprint`: the mean normal and the covariance of
the sub-texel slopes, which widens and orients the specular lobe, as in LEAN
mapping [1]_) instead of being point sampled.

Kinds
-----
``wood``
    varnished wood: early/late wood of different hue, mineral or sapwood streaks, pores along the grain.
``leather``
    grained leather: Worley-cell plateaus, two dyes, dye pooled in the grooves, pores.
``fabric``
    woven threads (plain or twill) of heathered yarn; fibres with anisotropic highlights
    (the fibre axis tilted by the yarn's twist), white or silk-tinted sheen.
``specular``
    polished metal of two alloys with oxide spots, brushed micro-scratches (stress case).
``relief``
    deep cobble-like blocks of several stones and a mortar: strong shadows and parallax (stress case).
``tile``
    glazed ceramic or lacquer: near-mirror highlights (roughness <= 0.05, sub-texel slopes
    included) over a two-pigment coloured base with bumps, glaze pooled in the hollows.

References
----------
.. [1] Olano, Baker, "LEAN mapping", I3D 2010 (slope moments filtered over a footprint).
.. [2] Dupuy, Heitz, Iehl, Poulin, Neyret, Ostromoukhov, "Linear efficient antialiased
   displacement and reflectance mapping", ACM TOG 32(6), 2013.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..color import RGB_TO_YUV
from .noise import gradient, smoothstep, spectral_noise, worley

__all__ = ["Surface", "KINDS", "KIND_IDS", "make_surface", "footprint", "SUBSAMPLES"]

#: Sub-samples per texel side of the fine relief integrated by :func:`footprint`.
SUBSAMPLES = 4


@dataclass
class Surface:
    """Per-texel material description, every field over the (h, w) tile.

    Attributes
    ----------
    height : ndarray, shape (h, w)
        Height in texel units (the footprint mean of the fine relief).
    albedo : ndarray, shape (3, h, w)
        Diffuse linear RGB reflectance in [0, 1].
    roughness : ndarray, shape (h, w)
        Perceptual GGX roughness in (0, 1]; the GGX width is ``alpha = roughness**2``.
    f0 : ndarray, shape (3, h, w)
        Specular reflectance at normal incidence (Schlick's Fresnel).
    ambient : float
        Strength of the ambient term (sky light reaching the texel, times its occlusion).
    normal : ndarray, shape (3, h, w), optional
        Footprint-mean unit normal (length <= 1: the shorter, the more the
        sub-texel normals spread); default the normal of ``height``.
    slope_cov : ndarray, shape (3, h, w), optional
        Covariance (xx, xy, yy) of the sub-texel slopes and of oriented fibres,
        added to ``alpha**2`` in the slope-space GGX lobe; default zero.
    interreflection : float
        Strength of one bounce off the neighbouring material into occluded
        texels: tints cavities by the neighbours' albedo.
    params : dict
        The drawn parameters, for provenance.
    """

    height: np.ndarray
    albedo: np.ndarray
    roughness: np.ndarray
    f0: np.ndarray
    ambient: float = 0.05
    normal: np.ndarray | None = None
    slope_cov: np.ndarray | None = None
    interreflection: float = 0.0
    params: dict = field(default_factory=dict)


def footprint(fine: np.ndarray, *, s: int = SUBSAMPLES):
    """Integrate a fine height field over texel footprints of ``s x s`` sub-samples.

    Parameters
    ----------
    fine : ndarray, shape (s h, s w)
        Periodic height in texel units, sampled ``s`` times per texel side.
    s : int

    Returns
    -------
    height : ndarray, shape (h, w)
        Footprint mean height.
    normal : ndarray, shape (3, h, w)
        Footprint mean of the unit normals: exact for the Lambertian term seen
        from above while no sub-sample faces away from the light.
    slope_cov : ndarray, shape (3, h, w)
        Covariance (xx, xy, yy) of the slopes (dh/dx, dh/dy) over the
        footprint: the second slope moments of LEAN mapping.
    """
    H, W = fine.shape
    h, w = H // s, W // s
    gx, gy = gradient(np.asarray(fine, dtype=np.float64))
    gx, gy = gx * s, gy * s  # per texel, not per sub-sample

    def box(f):
        return f.reshape(*f.shape[:-2], h, s, w, s).mean(axis=(-3, -1))

    nz = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
    normal = box(np.stack([-gx * nz, -gy * nz, nz]))
    mx, my = box(gx), box(gy)
    cov = np.stack([box(gx * gx) - mx * mx, box(gx * gy) - mx * my, box(gy * gy) - my * my])
    return box(fine), normal, cov


def _with_micro(macro: np.ndarray, rng, slope: float, *, scale=(1.0, 1.0), beta: float = 2.0, s: int = SUBSAMPLES):
    """A texel-resolved height plus sub-texel relief of RMS slope ``slope``, integrated per texel.

    The macro height is band-limited to the texel grid (the renderer
    interpolates it); the micro relief holds only frequencies above the
    grid's Nyquist limit, drawn ``s`` times per texel side and integrated by
    :func:`footprint`.

    Returns
    -------
    height : (h, w), normal : (3, h, w), slope_cov : (3, h, w)
        As for :func:`footprint`; the normal tilts with the macro slope.
    """
    h, w = macro.shape
    gx, gy = gradient(np.asarray(macro, dtype=np.float64))
    if slope <= 0:
        nz = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        return macro, np.stack([-gx * nz, -gy * nz, nz]), np.zeros((3, h, w))
    micro = spectral_noise((h * s, w * s), rng, beta=beta, scale=scale, lowest=0.5 * min(h, w))
    mgx, mgy = gradient(micro)
    rms = float(np.sqrt(np.mean(mgx * mgx + mgy * mgy))) * s
    mh, mn, cov = footprint(micro * (slope / rms if rms > 0 else 0.0), s=s)
    # Mean slope: the macro's plus the micro's residual mean; the normal keeps the micro's shortening.
    sx, sy = gx - mn[0] / mn[2], gy - mn[1] / mn[2]
    length = np.linalg.norm(mn, axis=0)
    nz = length / np.sqrt(1.0 + sx * sx + sy * sy)
    return macro + mh, np.stack([-sx * nz, -sy * nz, nz]), cov


def _fibre_cov(axis_angle: np.ndarray, across: float, along: float) -> np.ndarray:
    """Slope covariance of round fibres whose axis points at ``axis_angle`` (radians) in the plane.

    A fibre's slopes spread widely across its axis and little along it, so its
    highlight is a streak perpendicular to the fibre (anisotropic sheen).
    """
    c, s_ = np.cos(axis_angle), np.sin(axis_angle)
    # across-axis direction p = (-s, c), axis t = (c, s): cov = across^2 p p^T + along^2 t t^T
    a2, l2 = across**2, along**2
    return np.stack([a2 * s_ * s_ + l2 * c * c, (l2 - a2) * s_ * c, a2 * c * c + l2 * s_ * s_])


def _mix(a, b, t):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a[:, None, None] if a.ndim == 1 else a
    b = b[:, None, None] if b.ndim == 1 else b
    return a * (1 - t) + b * t


def _jitter_color(rng, base, spread):
    # Independent factors per channel: the hue moves, not only the brightness.
    return np.clip(np.asarray(base) * rng.uniform(1 - spread, 1 + spread, 3), 0.005, 0.95)


def _pick(rng, palette, count):
    """``count`` different entries of ``palette``, each jittered."""
    idx = rng.choice(len(palette), size=count, replace=False)
    return [_jitter_color(rng, palette[i], 0.12) for i in idx]


def _chroma_shape(rgb) -> tuple[float, float]:
    """How two-dimensional colours are in (U/Y, V/Y): the chroma covariance's eigenvalue ratio and |corr|.

    Parameters
    ----------
    rgb : array_like, shape (3, ...)
        Colours along the first axis.
    """
    c = np.tensordot(RGB_TO_YUV, np.asarray(rgb, dtype=np.float64).reshape(3, -1), axes=1)
    uv = c[1:] / np.maximum(c[:1], 1e-12)
    cov = np.cov(uv)
    ev = np.linalg.eigvalsh(cov)
    corr = abs(cov[0, 1]) / np.sqrt(max(cov[0, 0] * cov[1, 1], 1e-30))
    return float(ev[0] / max(ev[1], 1e-30)), float(corr)


def _pigments(rng, draw, paint, *, spread: float = 0.2, max_corr: float = 0.7, tries: int = 50):
    """An albedo field whose chroma spreads over a plane, and the pigments that paint it.

    Mixtures of two pigments, or of any number along one line in chroma, have
    one-dimensional chroma (U/Y and V/Y on one curve); measured materials
    spread over a plane. Pigments are drawn by ``draw(rng)`` and laid out by
    ``paint(pigments) -> (3, h, w)``, again (from the same generator:
    deterministic) until the painted field's chroma eigenvalue ratio reaches
    ``spread`` and its |corr(U/Y, V/Y)| stays below ``max_corr``; the best draw is kept.

    Returns
    -------
    albedo : ndarray, shape (3, h, w)
    pigments : list of ndarray, shape (3,)
    """
    best, best_score = None, -np.inf
    for _ in range(tries):
        cols = draw(rng)
        albedo = paint(cols)
        ratio, corr = _chroma_shape(albedo)
        score = min(ratio / spread, (1 - corr) / (1 - max_corr))
        if score > best_score:
            best, best_score = (albedo, cols), score
        if score >= 1:
            break
    return best


def _cells_for(shape, rng, lo, hi):
    size = rng.uniform(lo, hi)
    return size, max(3, int(round(shape[0] * shape[1] / size**2)))


def _blobs(shape, rng, beta, lo, hi, scale=(1.0, 1.0)):
    """A smooth 0..1 mask of patches: ``smoothstep(lo, hi, g)`` of a noise field ``g``.

    ``g``'s values are replaced by standard-normal quantiles of their ranks,
    so its histogram is exactly Gaussian on every tile: a mask covers the
    share of the tile its thresholds say, never none of a small tile.
    """
    from scipy.special import ndtri

    g = spectral_noise(shape, rng, beta=beta, scale=scale)
    ranks = np.argsort(np.argsort(g, axis=None)).reshape(g.shape)
    return smoothstep(lo, hi, ndtri((ranks + 0.5) / g.size))


def wood(shape, rng):
    h, w = shape
    rings = int(rng.integers(3, 8)) * max(1, round(w / 64))
    warp = 0.6 * spectral_noise(shape, rng, beta=3.0, scale=(0.6, 1.0))
    x = np.arange(w)[None, :] / w
    phase = rings * x + 0.12 * rings / 4 * warp
    r = phase % 1.0
    late = smoothstep(0.55, 0.8, r) * (1.0 - smoothstep(0.85, 1.0, r))
    grain = spectral_noise(shape, rng, beta=1.6, scale=(0.15, 2.5))

    def draw(g):
        early = _jitter_color(
            g, [[0.70, 0.52, 0.26], [0.74, 0.60, 0.34], [0.62, 0.46, 0.20], [0.78, 0.66, 0.42]][int(g.integers(4))], 0.1
        )
        # Latewood is darker and redder, not a scaled earlywood: its chroma differs.
        late_c = _jitter_color(g, early * np.array([1.0, 0.55, 0.4]) * g.uniform(0.35, 0.6), 0.1)
        # Mineral streaks (grey-green), sapwood (pale) or heartwood (violet-brown), independent of the rings.
        streak_c = _pick(g, [[0.30, 0.36, 0.30], [0.80, 0.78, 0.62], [0.26, 0.16, 0.20]], 1)[0]
        return early, late_c, streak_c

    streak = rng.uniform(0.5, 0.9) * _blobs(shape, rng, 3.0, -1.0, 1.0, scale=(0.2, 1.5))
    albedo, _ = _pigments(rng, draw, lambda p: _mix(_mix(p[0], p[1], late), p[2], streak) * (1 + 0.08 * grain)[None])
    depth = rng.uniform(0.15, 0.5)
    macro = -depth * late + 0.04 * grain
    pores = rng.uniform(0.05, 0.15)
    height, normal, cov = _with_micro(macro, rng, pores, scale=(0.15, 2.5), beta=1.5)
    rough0 = rng.uniform(0.22, 0.4)
    roughness = rough0 + 0.15 * late
    f0 = np.full((3, h, w), 0.04)  # varnish: a white dielectric highlight over coloured wood
    return Surface(
        height,
        albedo,
        roughness,
        f0,
        ambient=0.05,
        normal=normal,
        slope_cov=cov,
        interreflection=0.4,
        params=dict(rings=rings, groove_depth=depth, roughness=rough0, pore_slope=pores),
    )


def leather(shape, rng):
    cell, n = _cells_for(shape, rng, 6.0, 12.0)
    f1, f2, _ = worley(shape, n, rng)
    border = smoothstep(0.0, 0.35 * cell, f2 - f1)
    amp = rng.uniform(0.8, 2.0)
    macro = amp * (border**0.7 - 0.5) + 0.12 * spectral_noise(shape, rng, beta=1.8)
    palette = [
        [0.30, 0.16, 0.08],
        [0.10, 0.08, 0.07],
        [0.35, 0.07, 0.05],
        [0.55, 0.38, 0.22],
        [0.12, 0.18, 0.30],
        [0.20, 0.25, 0.12],
    ]
    # A second dye in patches, and an antique finish (a third dye) pooled in the grooves.
    patches = rng.uniform(0.4, 0.8) * _blobs(shape, rng, 2.5, -0.6, 0.8)
    pool, mottle = rng.uniform(0.4, 0.7), 1 + 0.1 * spectral_noise(shape, rng, beta=2.0)
    albedo, _ = _pigments(
        rng,
        lambda g: _pick(g, palette, 3),
        lambda p: _mix(p[2] * pool, _mix(p[0], p[1], patches), border) * mottle[None],
    )
    pores = rng.uniform(0.1, 0.25)
    height, normal, cov = _with_micro(macro, rng, pores)
    rough0 = rng.uniform(0.35, 0.6)
    roughness = rough0 + 0.25 * (1 - border)
    f0 = np.full((3, *shape), rng.uniform(0.03, 0.06))
    return Surface(
        height,
        albedo,
        roughness,
        f0,
        ambient=0.04,
        normal=normal,
        slope_cov=cov,
        interreflection=0.5,
        params=dict(cell_size=cell, cells=n, relief=amp, roughness=rough0, pore_slope=pores),
    )


def fabric(shape, rng):
    h, w = shape
    period = float(rng.choice([4.0, 5.0, 6.0, 8.0]))
    kx, ky = max(2, round(w / period)), max(2, round(h / period))
    u = np.arange(w)[None, :] * kx / w + np.zeros((h, 1))
    v = np.arange(h)[:, None] * ky / h + np.zeros((1, w))
    i, j = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - i, v - j
    twill = bool(rng.integers(2))
    warp_top = ((i + j) % 3 == 0) if twill and kx % 3 == 0 and ky % 3 == 0 else ((i + j) % 2 == 0)
    amp = rng.uniform(0.8, 1.8)
    across_warp = np.sqrt(np.clip(1 - (2 * fu - 1) ** 2, 0, 1))
    across_weft = np.sqrt(np.clip(1 - (2 * fv - 1) ** 2, 0, 1))
    bulge_warp = 0.65 + 0.35 * np.cos(np.pi * (2 * fv - 1))
    bulge_weft = 0.65 + 0.35 * np.cos(np.pi * (2 * fu - 1))
    fibres_warp = spectral_noise(shape, rng, beta=1.5, scale=(0.2, 3.0))
    fibres_weft = spectral_noise(shape, rng, beta=1.5, scale=(3.0, 0.2))
    h_warp = amp * across_warp * bulge_warp + 0.08 * fibres_warp
    h_weft = amp * across_weft * bulge_weft + 0.08 * fibres_weft
    on_top = np.where(warp_top, h_warp >= 0.6 * h_weft, h_weft < 0.6 * h_warp)
    macro = np.where(on_top, h_warp, h_weft)
    # Heathered yarn: each thread spins fibres of two dyes; warp and weft differ.
    heather = smoothstep(-0.6, 0.6, np.where(on_top, fibres_warp, fibres_weft))
    shade = 0.75 + 0.25 * np.where(on_top, across_warp, across_weft)
    albedo, _ = _pigments(
        rng,
        lambda g: list(g.uniform(0.05, 0.8, (4, 3))),
        lambda p: np.where(on_top[None], _mix(p[0], p[1], heather), _mix(p[2], p[3], heather)) * shade[None],
    )
    fuzz = rng.uniform(0.05, 0.15)
    height, normal, cov = _with_micro(macro, rng, fuzz)
    # Fibres: twisted about the thread axis (warp along y, weft along x), highlights across them.
    twist = np.deg2rad(rng.uniform(10.0, 35.0))
    across, along = rng.uniform(0.5, 0.9), rng.uniform(0.05, 0.15)
    cov = cov + np.where(
        on_top[None],
        _fibre_cov(np.full(shape, np.pi / 2 + twist), across, along),
        _fibre_cov(np.full(shape, -twist), across, along),
    )
    rough0 = rng.uniform(0.3, 0.5)
    roughness = np.full(shape, rough0) + 0.05 * fibres_warp
    silk = bool(rng.random() < 0.4)  # silk-like fibres carry their dye into the sheen
    f0 = 0.04 + (0.3 * albedo if silk else np.zeros((3, h, w)))
    return Surface(
        height,
        albedo,
        roughness,
        f0,
        ambient=0.06,
        normal=normal,
        slope_cov=cov,
        interreflection=0.5,
        params=dict(
            thread_period=period,
            twill=twill,
            relief=amp,
            roughness=rough0,
            twist_deg=float(np.rad2deg(twist)),
            fibre_slope_across=across,
            fibre_slope_along=along,
            silk=silk,
        ),
    )


_METALS = [[0.95, 0.93, 0.88], [0.95, 0.64, 0.54], [0.91, 0.78, 0.34], [0.56, 0.57, 0.58], [0.98, 0.82, 0.76]]


def specular(shape, rng):
    undulation = rng.uniform(0.15, 0.4)
    macro = undulation * spectral_noise(shape, rng, beta=3.5)
    alloy = _blobs(shape, rng, 3.0, -0.5, 0.5)  # two alloys (plating worn through, inlay)
    oxide = rng.uniform(0.6, 1.0) * _blobs(shape, rng, 2.5, 0.0, 1.5)  # tarnish, verdigris or rust
    glow = rng.uniform(0.03, 0.1)
    # Multiple scattering between a rough metal's facets leaves a faint diffuse glow of the metal's own colour.
    albedo, (tint_a, tint_b, _) = _pigments(
        rng,
        lambda g: _pick(g, _METALS, 2) + _pick(g, [[0.20, 0.45, 0.35], [0.45, 0.25, 0.12], [0.14, 0.13, 0.20]], 1),
        lambda p: _mix(_mix(p[0], p[1], alloy) * glow, p[2], oxide),
    )
    f0 = _mix(_mix(tint_a, tint_b, alloy), np.full(3, 0.04), oxide)
    scratches = rng.uniform(0.02, 0.08)  # brushed: micro-grooves along one direction
    height, normal, cov = _with_micro(macro, rng, scratches, scale=(0.1, 4.0), beta=1.5)
    rough0 = rng.uniform(0.08, 0.2)
    roughness = rough0 * (1 + 0.3 * np.clip(spectral_noise(shape, rng, beta=2.0), -2, 2) / 2) + 0.4 * oxide
    return Surface(
        height,
        albedo,
        roughness,
        f0,
        ambient=0.02,
        normal=normal,
        slope_cov=cov,
        interreflection=0.2,
        params=dict(
            undulation=undulation,
            roughness=rough0,
            tint=[float(t) for t in tint_a],
            tint_b=[float(t) for t in tint_b],
            scratch_slope=scratches,
        ),
    )


def relief(shape, rng):
    cell, n = _cells_for(shape, rng, 10.0, 18.0)
    f1, f2, cid = worley(shape, n, rng)
    block = smoothstep(0.0, 0.5 * cell, f2 - f1) ** 0.5
    amp = rng.uniform(4.0, 8.0)
    macro = amp * block + 0.15 * amp * spectral_noise(shape, rng, beta=2.2)
    # Stones of different hues: slate, brick, sandstone, serpentine, granite.
    stone_palette = [[0.25, 0.30, 0.40], [0.55, 0.25, 0.18], [0.62, 0.52, 0.30], [0.30, 0.38, 0.26], [0.45, 0.42, 0.40]]
    stone_of = np.arange(n) % 2  # both stones, whatever the number of cells
    per_cell = rng.uniform(0.6, 1.2, n)
    # Weathering: a stain (lichen, iron, soot) over stones and mortar alike.
    stain = rng.uniform(0.4, 0.8) * _blobs(shape, rng, 2.5, -1.0, 1.0)

    def paint(p):
        base = np.moveaxis(np.array(p[:2])[stone_of[cid]], -1, 0) * per_cell[cid][None]  # (3, h, w)
        return _mix(_mix(p[2], base, block), p[3], stain)

    albedo, _ = _pigments(
        rng,
        lambda g: (
            _pick(g, stone_palette, 2)
            + _pick(g, [[0.20, 0.19, 0.18], [0.42, 0.38, 0.30], [0.30, 0.22, 0.18]], 1)
            + _pick(g, [[0.20, 0.30, 0.12], [0.50, 0.40, 0.20], [0.12, 0.12, 0.14]], 1)
        ),
        paint,
    )
    grit = rng.uniform(0.15, 0.3)
    height, normal, cov = _with_micro(macro, rng, grit)
    rough0 = rng.uniform(0.45, 0.75)
    roughness = np.full(shape, rough0)
    f0 = np.full((3, *shape), 0.04)
    return Surface(
        height,
        albedo,
        roughness,
        f0,
        ambient=0.05,
        normal=normal,
        slope_cov=cov,
        interreflection=0.6,
        params=dict(cell_size=cell, cells=n, relief=amp, roughness=rough0, grit_slope=grit),
    )


#: Largest effective roughness of the ``tile`` kind, sub-texel slopes included.
TILE_ROUGHNESS = 0.05


def tile(shape, rng):
    glazes = [
        [0.08, 0.16, 0.55],
        [0.35, 0.55, 0.42],
        [0.75, 0.55, 0.12],
        [0.45, 0.06, 0.05],
        [0.85, 0.84, 0.78],
        [0.06, 0.30, 0.35],
    ]
    motif = _blobs(shape, rng, 4.0, 0.2, 0.5)  # a painted pattern in a second glaze
    spots = rng.uniform(0.4, 0.8) * _blobs(shape, rng, 2.5, -1.0, 1.0)  # a variegated third glaze
    bumps = rng.uniform(0.3, 0.8)
    macro = bumps * spectral_noise(shape, rng, beta=4.0) + 0.3 * bumps * spectral_noise(shape, rng, beta=2.5)
    # The glaze pools in the hollows, where it is thicker: darker and more saturated there.
    hollow = smoothstep(0.0, -1.0, macro / max(bumps, 1e-9))
    pooled = (1 - 0.5 * hollow)[None] ** np.array([1.0, 1.6, 2.2])[:, None, None]
    albedo, _ = _pigments(
        rng, lambda g: _pick(g, glazes, 3), lambda p: _mix(_mix(p[0], p[1], motif), p[2], spots) * pooled
    )
    # Effective width alpha_eff^2 = roughness^4 + the largest sub-texel slope variance <= r_eff^4.
    r_eff = rng.uniform(0.035, TILE_ROUGHNESS)
    micro_share = rng.uniform(0.2, 0.5)
    slope = np.sqrt(2 * micro_share) * r_eff**2  # RMS over both axes: per-axis variance share * r_eff^4
    height, normal, cov = _with_micro(macro, rng, slope)
    budget = r_eff**4 - MIN_ROUGHNESS**4
    peak = 0.5 * (cov[0] + cov[2]) + np.sqrt(0.25 * (cov[0] - cov[2]) ** 2 + cov[1] ** 2)  # largest eigenvalue
    cov = cov * np.minimum(1.0, budget / np.maximum(peak, 1e-30))[None]  # a glaze this smooth, not rougher
    peak = np.minimum(peak, budget)
    roughness = (r_eff**4 - peak) ** 0.25
    f0 = np.full((3, *shape), rng.uniform(0.04, 0.06))  # glaze: a white dielectric mirror highlight
    return Surface(
        height,
        albedo,
        roughness,
        f0,
        ambient=0.03,
        normal=normal,
        slope_cov=cov,
        interreflection=0.2,
        params=dict(bumps=bumps, roughness=r_eff, micro_slope=slope),
    )


KINDS = {"wood": wood, "leather": leather, "fabric": fabric, "specular": specular, "relief": relief, "tile": tile}

#: A fixed number per kind for the database's seed sequences: adding a kind never changes the others.
KIND_IDS = {"fabric": 0, "leather": 1, "relief": 2, "specular": 3, "wood": 4, "tile": 5}

#: Smallest roughness a surface keeps (an alpha^2 of 1.6e-7: the lobe stays finite in float32).
MIN_ROUGHNESS = 0.02


def make_surface(kind: str, shape, rng: np.random.Generator) -> Surface:
    """Build the surface of one material of ``kind`` on an (h, w) tile."""
    s = KINDS[kind](tuple(shape), rng)
    s.albedo = np.clip(s.albedo, 0.0, 1.0)
    s.roughness = np.clip(s.roughness, MIN_ROUGHNESS, 1.0)
    s.f0 = np.clip(s.f0, 0.0, 1.0)
    s.params = {
        "kind": kind,
        **{k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in s.params.items()},
    }
    return s
