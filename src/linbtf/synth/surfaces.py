"""Procedural material surfaces: height field, albedo, roughness and specular colour.

Each kind draws its parameters from the seeded generator, so materials of one
kind differ from each other, and builds its fields from tileable noise
(:mod:`linbtf.synth.noise`). Heights are in texel units (a height of 1 equals
one texel spacing), so relief, shadows and parallax keep their proportions at
any tile size; feature sizes are in texels too, so a larger tile shows more of
the same material rather than a magnified one.

Kinds
-----
``wood``      varnished wood: ring stripes with warped grain, shallow latewood grooves.
``leather``   grained leather: Worley-cell plateaus separated by grooves, mottled dye.
``fabric``    woven threads (plain or twill), two thread colours, rough fibres.
``specular``  smooth, nearly mirror-like tinted metal with gentle undulation (stress case).
``relief``    deep cobble-like blocks with mortar grooves: strong shadows and parallax (stress case).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .noise import smoothstep, spectral_noise, worley

__all__ = ["Surface", "KINDS", "make_surface"]


@dataclass
class Surface:
    """Per-texel material description, every field over the (h, w) tile.

    Attributes
    ----------
    height : ndarray, shape (h, w)
        Height in texel units.
    albedo : ndarray, shape (3, h, w)
        Diffuse linear RGB reflectance in [0, 1].
    roughness : ndarray, shape (h, w)
        Perceptual GGX roughness in (0, 1]; the GGX width is ``alpha = roughness**2``.
    f0 : ndarray, shape (3, h, w)
        Specular reflectance at normal incidence (Schlick's Fresnel).
    ambient : float
        Strength of the ambient / interreflection term.
    params : dict
        The drawn parameters, for provenance.
    """

    height: np.ndarray
    albedo: np.ndarray
    roughness: np.ndarray
    f0: np.ndarray
    ambient: float = 0.05
    params: dict = field(default_factory=dict)


def _mix(a, b, t):
    a = np.asarray(a, dtype=np.float64)[:, None, None]
    b = np.asarray(b, dtype=np.float64)[:, None, None]
    return a * (1 - t) + b * t


def _jitter_color(rng, base, spread):
    return np.clip(np.asarray(base) * rng.uniform(1 - spread, 1 + spread, 3), 0.005, 0.95)


def _cells_for(shape, rng, lo, hi):
    size = rng.uniform(lo, hi)
    return size, max(3, int(round(shape[0] * shape[1] / size**2)))


def wood(shape, rng):
    h, w = shape
    rings = int(rng.integers(3, 8)) * max(1, round(w / 64))
    warp = 0.6 * spectral_noise(shape, rng, 3.0, scale=(0.6, 1.0))
    x = np.arange(w)[None, :] / w
    phase = rings * x + 0.12 * rings / 4 * warp
    r = phase % 1.0
    late = smoothstep(0.55, 0.8, r) * (1.0 - smoothstep(0.85, 1.0, r))
    grain = spectral_noise(shape, rng, 1.6, scale=(0.15, 2.5))
    early = _jitter_color(rng, rng.choice([[0.62, 0.40, 0.20], [0.70, 0.52, 0.30], [0.45, 0.26, 0.12]]), 0.15)
    late_c = early * rng.uniform(0.35, 0.6)
    albedo = _mix(early, late_c, late) * (1 + 0.08 * grain)[None]
    depth = rng.uniform(0.15, 0.5)
    height = -depth * late + 0.04 * grain
    rough0 = rng.uniform(0.22, 0.4)
    roughness = rough0 + 0.15 * late
    f0 = np.full((3, h, w), 0.04)
    return Surface(height, albedo, roughness, f0, ambient=0.05,
                   params=dict(rings=rings, groove_depth=depth, roughness=rough0))


def leather(shape, rng):
    cell, n = _cells_for(shape, rng, 6.0, 12.0)
    f1, f2, _ = worley(shape, n, rng)
    border = smoothstep(0.0, 0.35 * cell, f2 - f1)
    mott = spectral_noise(shape, rng, 2.5)
    amp = rng.uniform(0.8, 2.0)
    height = amp * (border**0.7 - 0.5) + 0.12 * spectral_noise(shape, rng, 1.8)
    palette = [[0.30, 0.16, 0.08], [0.06, 0.05, 0.05], [0.35, 0.07, 0.05], [0.55, 0.38, 0.22]]
    base = _jitter_color(rng, palette[int(rng.integers(len(palette)))], 0.15)
    albedo = base[:, None, None] * (0.6 + 0.4 * border)[None] * (1 + 0.1 * mott)[None]
    rough0 = rng.uniform(0.35, 0.6)
    roughness = rough0 + 0.25 * (1 - border)
    f0 = np.full((3, *shape), rng.uniform(0.03, 0.06))
    return Surface(height, albedo, roughness, f0, ambient=0.04,
                   params=dict(cell_size=cell, cells=n, relief=amp, roughness=rough0))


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
    fibres_warp = spectral_noise(shape, rng, 1.5, scale=(0.2, 3.0))
    fibres_weft = spectral_noise(shape, rng, 1.5, scale=(3.0, 0.2))
    h_warp = amp * across_warp * bulge_warp + 0.08 * fibres_warp
    h_weft = amp * across_weft * bulge_weft + 0.08 * fibres_weft
    on_top = np.where(warp_top, h_warp >= 0.6 * h_weft, h_weft < 0.6 * h_warp)
    height = np.where(on_top, h_warp, h_weft)
    c_warp = rng.uniform(0.05, 0.8, 3)
    c_weft = np.clip(c_warp * rng.uniform(0.4, 1.3, 3), 0.02, 0.9) if rng.random() < 0.5 else rng.uniform(0.05, 0.8, 3)
    shade = 0.75 + 0.25 * np.where(on_top, across_warp, across_weft)
    albedo = np.where(on_top[None], c_warp[:, None, None], c_weft[:, None, None]) * shade[None]
    albedo = albedo * (1 + 0.1 * np.where(on_top, fibres_warp, fibres_weft))[None]
    rough0 = rng.uniform(0.6, 0.9)
    roughness = np.full(shape, rough0) + 0.05 * fibres_warp
    f0 = np.full((3, h, w), 0.03)
    return Surface(height, albedo, roughness, f0, ambient=0.06,
                   params=dict(thread_period=period, twill=twill, relief=amp, roughness=rough0))


def specular(shape, rng):
    undulation = rng.uniform(0.15, 0.4)
    height = undulation * spectral_noise(shape, rng, 3.5)
    tint = rng.choice([[0.95, 0.93, 0.88], [0.95, 0.64, 0.54], [0.91, 0.78, 0.34], [0.56, 0.57, 0.58]])
    f0 = np.broadcast_to(np.asarray(tint)[:, None, None], (3, *shape)).copy()
    rough0 = rng.uniform(0.08, 0.2)
    roughness = rough0 * (1 + 0.3 * np.clip(spectral_noise(shape, rng, 2.0), -2, 2) / 2)
    albedo = np.full((3, *shape), rng.uniform(0.01, 0.04))
    return Surface(height, albedo, roughness, f0, ambient=0.02,
                   params=dict(undulation=undulation, roughness=rough0, tint=list(map(float, tint))))


def relief(shape, rng):
    cell, n = _cells_for(shape, rng, 10.0, 18.0)
    f1, f2, cid = worley(shape, n, rng)
    block = smoothstep(0.0, 0.5 * cell, f2 - f1) ** 0.5
    amp = rng.uniform(4.0, 8.0)
    height = amp * block + 0.15 * amp * spectral_noise(shape, rng, 2.2)
    per_cell = rng.uniform(0.6, 1.2, n)
    base = _jitter_color(rng, [0.45, 0.42, 0.38], 0.2)
    mortar = np.asarray([0.2, 0.19, 0.18])
    albedo = _mix(mortar, base, block) * per_cell[cid][None]
    rough0 = rng.uniform(0.45, 0.75)
    roughness = np.full(shape, rough0)
    f0 = np.full((3, *shape), 0.04)
    return Surface(height, albedo, roughness, f0, ambient=0.05,
                   params=dict(cell_size=cell, cells=n, relief=amp, roughness=rough0))


KINDS = {"wood": wood, "leather": leather, "fabric": fabric, "specular": specular, "relief": relief}


def make_surface(kind: str, shape, rng: np.random.Generator) -> Surface:
    """Build the surface of one material of ``kind`` on an (h, w) tile."""
    s = KINDS[kind](tuple(shape), rng)
    s.albedo = np.clip(s.albedo, 0.0, 1.0)
    s.roughness = np.clip(s.roughness, 0.03, 1.0)
    s.f0 = np.clip(s.f0, 0.0, 1.0)
    s.params = {"kind": kind, **{k: (float(v) if isinstance(v, (np.floating, float)) else v)
                                 for k, v in s.params.items()}}
    return s
