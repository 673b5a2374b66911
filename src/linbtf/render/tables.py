"""Flat lookup tables of a model or BTF for the Dr.Jit kernel (:mod:`linbtf.render.kernel`).

Everything the plugin's ``eval``, ``pdf`` and ``sample`` need is computed
here once per material, in NumPy, as flat float32/uint32 arrays that the
kernel reads with gathers; the kernel itself holds no data and makes no
decision that depends on a wavefront. The arrays are:

Point location (barycentric interpolation, :mod:`.directions`)
    For each triangulated direction set (the distinct views; each distinct
    light set) a uniform grid of ``G x G`` cells over the square
    ``[-pi/2, pi/2]^2`` of the azimuthal-equidistant plane, and for each cell
    the Delaunay triangles whose bounding box meets it and the hull edges
    that can be nearest to a point of it. A query then tests a handful of
    triangles instead of a search: the first whose barycentric coordinates
    are all ``>= -TOL`` wins (clipped and renormalised as
    :meth:`~.directions.HemisphereInterpolator.weights` does); a query in no
    triangle takes the nearest of the cell's candidate edges (first in hull
    order among equals, as the NumPy code). Candidate edges: with ``c`` the
    cell centre and ``h`` its half diagonal, every point ``p`` of the cell has
    ``|d(p, e) - d(c, e)| <= h``, so an edge with ``d(c, e) > min_e' d(c, e') + 2 h``
    is never the nearest one.

Nearest direction (``method="nearest"``, the sampler's nearest view)
    The same grid, each cell listing the measured directions that can be
    nearest (largest dot product) to a query in it. The inverse of the
    azimuthal-equidistant map is 1-Lipschitz (the sphere's metric
    ``dtheta^2 + sin^2 theta dphi^2`` is below the plane's
    ``dtheta^2 + theta^2 dphi^2``), so the angle between a query in the cell
    and its centre's direction is at most ``h`` and the same ``2 h`` bound
    applies to angles.

Angular rows
    Per channel a table whose first ``n`` rows are the measured rows (of
    ``U[:, :r]`` for a model, of the BTF matrix for a BTF) and, for the
    smooth method, per measured view ``(d + 4)`` more rows
    ``G_s @ F[rows_j]``: the RBF cardinal matrix of the view's light set
    (:mod:`.angular`) applied once, so that at run time the weights are the
    Gaussian kernel values and the affine tail ``[1, x, y, z]`` of the query
    light (``d + 4`` numbers), not a dense ``d``-vector from a solve.

Coefficient planes
    For a model, per channel ``X = (S[:r] * V[:, :r])`` laid out texel-major
    (the ``r`` coefficients of a texel contiguous, padded to a multiple of 4
    so the kernel gathers them 4 at a time), with a mip pyramid of 2 x 2 box
    averages: a linear model prefilters exactly (the mean of texels'
    coefficients is the coefficients of the texels' mean, in the fitted
    channel space). For a BTF the matrix itself, row-major.

References
----------
.. [1] M. de Berg et al., "Computational Geometry", 3rd ed., Springer 2008,
   ch. 6 (point location) and 9 (Delaunay triangulations).
.. [2] L. Williams, "Pyramidal parametrics", SIGGRAPH 1983 (mip maps).
"""

from __future__ import annotations

import numpy as np

from ..btf import cosine_in_data
from ..color import COLOR_MODELS, EPS, YUV_TO_RGB
from ..model import LinearModel
from .directions import HemisphereInterpolator, pair_interpolator

__all__ = ["EXTENT", "GRID", "TOL", "KernelTables", "LocateGrid", "NearestGrid", "mip_pyramid", "segment_distance"]

#: Cells per side of the lookup grids.
GRID = 48
#: Barycentric coordinates down to -TOL count as inside (float32 rounding on shared edges).
TOL = 1e-6
#: Half the side of the gridded square: directions above the horizon project to ``|p| < pi / 2``.
EXTENT = np.pi / 2


def _cells(grid: int):
    """Cell centres (G*G, 2), half diagonal, cell side; cell index = ix + G * iy."""
    side = 2 * EXTENT / grid
    c = -EXTENT + side * (np.arange(grid) + 0.5)
    cx, cy = np.meshgrid(c, c, indexing="xy")
    return np.column_stack([cx.ravel(), cy.ravel()]), side * np.sqrt(0.5), side


def _csr(lists) -> tuple[np.ndarray, np.ndarray]:
    """(start (cells + 1,), items) of a list of index lists."""
    start = np.zeros(len(lists) + 1, dtype=np.uint32)
    start[1:] = np.cumsum([len(x) for x in lists])
    items = np.concatenate([np.asarray(x, dtype=np.uint32) for x in lists]) if lists else np.zeros(0, np.uint32)
    return start, items


#: Points per cell side at which a cell's candidate triangles are tried, to order them by cover.
COVER_POINTS = 4


def _by_cover(lists, transform: np.ndarray, centres: np.ndarray, side: float) -> list[np.ndarray]:
    """Each cell's candidate triangles, the ones that cover most of the cell first.

    The kernel tries a cell's candidates in turn and stops at the first that holds the point, so
    the order decides how many it tries: by the share of a ``COVER_POINTS`` x ``COVER_POINTS``
    lattice in the cell that each triangle holds (stable among equals, so the order is reproducible).
    """
    offs = (np.arange(COVER_POINTS) + 0.5) / COVER_POINTS - 0.5
    ox, oy = np.meshgrid(offs * side, offs * side, indexing="xy")
    lattice = np.column_stack([ox.ravel(), oy.ravel()])  # (m, 2) offsets from the cell centre
    cell = np.repeat(np.arange(len(lists)), [len(x) for x in lists])
    tri = np.concatenate(lists) if len(cell) else np.zeros(0, np.int64)
    if not len(tri):
        return lists
    p = centres[cell][:, None, :] + lattice[None]  # (pairs, m, 2)
    T = transform[tri]
    d = p - T[:, None, 4:6]
    b0 = T[:, None, 0] * d[..., 0] + T[:, None, 1] * d[..., 1]
    b1 = T[:, None, 2] * d[..., 0] + T[:, None, 3] * d[..., 1]
    cover = ((b0 >= -TOL) & (b1 >= -TOL) & (1 - b0 - b1 >= -TOL)).sum(axis=1)
    out, at = [], 0
    for x in lists:
        c = cover[at : at + len(x)]
        out.append(x[np.argsort(-c, kind="stable")])
        at += len(x)
    return out


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (q, e) of points p (q, 2) to segments a-b (e, 2)."""
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    ap = p[:, None, :] - a[None]
    t = np.clip(np.einsum("qej,ej->qe", ap, ab) / length2, 0.0, 1.0)
    gap = ap - t[..., None] * ab
    return np.sqrt(np.einsum("qej,qej->qe", gap, gap))


class LocateGrid:
    """Triangles and hull edges per grid cell of one :class:`~.directions.HemisphereInterpolator`.

    Attributes
    ----------
    transform : ndarray, shape (t, 6), float64
        Per triangle ``(T00, T01, T10, T11, r0, r1)``: barycentric
        ``b = T (p - r)``, ``b2 = 1 - b0 - b1`` (scipy's ``Delaunay.transform``).
    vertices : ndarray, shape (t, 3), int64
    tri_start, tri_items : ndarray of uint32
        CSR lists of triangles per cell.
    edge_a, edge_ab : ndarray, shape (e, 2)
        Hull edges: start point and direction; ``edges`` (e, 2) their vertices.
    edge_start, edge_items : ndarray of uint32
        CSR lists of candidate hull edges per cell.
    """

    def __init__(self, hemi: HemisphereInterpolator, *, grid: int = GRID):
        self.grid = grid
        centres, half_diag, side = _cells(grid)
        pts = hemi.points
        if hemi._delaunay is not None:
            tri = hemi._delaunay
            self.transform = np.column_stack(
                [
                    tri.transform[:, 0, 0],
                    tri.transform[:, 0, 1],
                    tri.transform[:, 1, 0],
                    tri.transform[:, 1, 1],
                    tri.transform[:, 2, 0],
                    tri.transform[:, 2, 1],
                ]
            )
        else:
            self.transform = np.zeros((0, 6))
        self.vertices = hemi.triangles.astype(np.int64)
        lo_c, hi_c = centres - side / 2, centres + side / 2
        lists = []
        if len(self.vertices):
            tp = pts[self.vertices]  # (t, 3, 2)
            lo_t, hi_t = tp.min(axis=1) - 1e-7, tp.max(axis=1) + 1e-7
            meet = (
                (lo_t[None, :, 0] <= hi_c[:, None, 0])
                & (hi_t[None, :, 0] >= lo_c[:, None, 0])
                & (lo_t[None, :, 1] <= hi_c[:, None, 1])
                & (hi_t[None, :, 1] >= lo_c[:, None, 1])
            )
            lists = _by_cover([np.flatnonzero(row) for row in meet], self.transform, centres, side)
        else:
            lists = [np.zeros(0, np.int64)] * len(centres)
        self.tri_start, self.tri_items = _csr(lists)
        self.edges = hemi.hull.astype(np.int64)
        if len(self.edges):
            a, b = pts[self.edges[:, 0]], pts[self.edges[:, 1]]
            d = segment_distance(centres, a, b)
            near = d <= d.min(axis=1, keepdims=True) + 2 * half_diag + 1e-9
            self.edge_a, self.edge_ab = a, b - a
            self.edge_start, self.edge_items = _csr([np.flatnonzero(row) for row in near])
        else:
            self.edge_a = self.edge_ab = np.zeros((0, 2))
            self.edge_start, self.edge_items = _csr([np.zeros(0, np.int64)] * len(centres))


class NearestGrid:
    """Measured directions that can be nearest to a query, per grid cell.

    Attributes
    ----------
    directions : ndarray, shape (d, 3)
    start, items : ndarray of uint32
        CSR lists of candidate directions per cell.
    """

    def __init__(self, directions, *, grid: int = GRID):
        self.grid = grid
        d = np.asarray(directions, dtype=np.float64)
        self.directions = d / np.linalg.norm(d, axis=1, keepdims=True)
        centres, half_diag, _ = _cells(grid)
        theta = np.hypot(centres[:, 0], centres[:, 1])
        s = np.where(theta > 0, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0)
        c3 = np.column_stack([centres[:, 0] * s, centres[:, 1] * s, np.cos(theta)])  # the cell centres' directions
        ang = np.arccos(np.clip(c3 @ self.directions.T, -1.0, 1.0))
        near = ang <= ang.min(axis=1, keepdims=True) + 2 * half_diag + 1e-9
        self.start, self.items = _csr([np.flatnonzero(row) for row in near])


def mip_pyramid(planes: np.ndarray, shape: tuple[int, int]) -> list[np.ndarray]:
    """Mip levels of texel planes by 2 x 2 box averages.

    Parameters
    ----------
    planes : ndarray, shape (h * w, r)
        One row per texel (``x + w * y``).
    shape : (h, w)

    Returns
    -------
    list of ndarray, shape (h_l * w_l, r)
        Level 0 is ``planes``; level ``l + 1`` averages 2 x 2 texels of level
        ``l`` (an odd last row or column is averaged with its wrap-around
        neighbour, the texture tiles), down to a single texel.
    """
    h, w = shape
    level = planes.reshape(h, w, -1).astype(np.float64)
    out = [planes]
    while level.shape[0] > 1 or level.shape[1] > 1:
        if level.shape[0] > 1:
            if level.shape[0] % 2:
                level = np.concatenate([level, level[:1]], axis=0)
            level = 0.5 * (level[0::2] + level[1::2])
        if level.shape[1] > 1:
            if level.shape[1] % 2:
                level = np.concatenate([level, level[:, :1]], axis=1)
            level = 0.5 * (level[:, 0::2] + level[:, 1::2])
        out.append(level.reshape(-1, level.shape[2]).astype(planes.dtype))
    return out


class KernelTables:
    """Everything the Dr.Jit kernel reads for one material, as NumPy arrays.

    Parameters
    ----------
    source : LinearModel or Btf
    rank : int, optional
        Components of a model.
    method : {"interpolate", "nearest", "smooth"}
    cosine_included : bool
        Whether the data includes the light's cosine (the plugin divides the
        interpolated cosine of the measured rows out).

    Attributes
    ----------
    is_model : bool
    r4 : dict of int
        Per channel index (model), its components padded to a multiple of 4.
    angular : dict of ndarray, shape (N, r4[i]), or None
        Per channel index (model) the rows the weights refer to: the n
        measured rows of ``U``, then the smooth rows (smooth method).
    cos_rows : ndarray, shape (N,)
        The light cosine (or its log, for a log-luminance model) of the same rows.
    level0 : dict of ndarray
        Per channel index, the texel-major coefficients (model: (m, r4[i])) or
        the BTF's rows (BTF: (m, N)); :meth:`planes` adds the mip levels.
    level_shapes : list of (h, w)
    """

    def __init__(self, source, *, rank=None, method: str = "interpolate", cosine_included: bool | None = None):
        self.source, self.method = source, method
        self.is_model = isinstance(source, LinearModel)
        sampling = source.sampling
        self.n = sampling.n
        self.shape = source.shape
        self.color_model = source.color_model
        names = COLOR_MODELS[source.color_model]
        present = source.channel_names if self.is_model else tuple(source.channels)
        # Channels in the colour model's order; a luminance-only source leaves chroma None (decoded as 0).
        self.channel_index = [present.index(c) if c in present else None for c in names]
        if len(present) == 1 and source.color_model == "rgb":
            self.channel_index = [0, 0, 0]
        self.cosine_included = cosine_in_data(source.meta) if cosine_included is None else bool(cosine_included)
        self.log_cosine = source.color_model == "ubo2014"
        lc = np.clip(sampling.light[:, 2], 1e-6, None)
        cos_rows = np.log(lc) if self.log_cosine else lc
        self.pairs = pair_interpolator(sampling)
        self.views = LocateGrid(self.pairs.views)
        self.lights = [LocateGrid(h) for h in self.pairs.lights]
        self.view_nearest = NearestGrid(self.pairs.views.directions)
        self.light_nearest = [NearestGrid(h.directions) for h in self.pairs.lights]
        self.view_dirs = self.pairs.views.directions
        self.view_light_set = self.pairs.view_light_set
        self.row_table = self.pairs._row_table
        self.single_view = len(self.pairs.view_rows) == 1

        # -- angular rows per channel ---------------------------------------------------------------
        uniq = sorted({i for i in self.channel_index if i is not None})
        if self.is_model:
            # Each channel its own rank unless one is given (as linbtf.render.evaluate), zero-padded to its own
            # multiple of 4: a model of ranks 21/1/1 gathers 6 + 1 + 1 packets a row, not 3 x 6.
            own = source.channel_ranks(rank)  # each channel's own, or min(rank, its own)
            ranks = {i: own[present[i]] for i in uniq}
            self.rank = rank
            self.r4 = {i: (ri + 3) // 4 * 4 for i, ri in ranks.items()}
            base, planes = {}, {}
            for i in uniq:
                cm, ri = source.channels[present[i]], ranks[i]
                U = np.zeros((self.n, self.r4[i]))
                U[:, :ri] = cm.U[:, :ri]
                X = np.zeros((cm.V.shape[0], self.r4[i]), dtype=np.float32)
                X[:, :ri] = cm.V[:, :ri] * cm.S[:ri]
                base[i] = U
                planes[i] = X
            self.level0 = planes
        else:
            self.rank = None
            base = {i: np.asarray(source.data[i], dtype=np.float64) for i in uniq}
        h, w = self.shape
        self.level_shapes = []
        while True:
            self.level_shapes.append((h, w))
            if h == 1 and w == 1:
                break
            h, w = (h + 1) // 2 if h > 1 else 1, (w + 1) // 2 if w > 1 else 1

        # -- the smooth rows: G @ F[rows_j] per view of a smooth light set ---------------------------
        self.smooth_offset = np.full(len(self.pairs.view_rows), -1, dtype=np.int64)
        self.smooth_sets = []  # per light set: None (barycentric) or (directions (d, 3), sigma, tail)
        ext = {i: [base[i]] for i in uniq}
        ext_cos = [cos_rows]
        self.max_lights = max(len(h) for h in self.pairs.lights)
        if method == "smooth":
            from .evaluate import smooth_interpolator

            smooth = smooth_interpolator(source)
            self.smooth_sets = [(h.directions, h.sigma, h.tail) if h.smooth else None for h in smooth.lights]
            at = self.n
            for j, rows in enumerate(self.pairs.view_rows):
                hemi = smooth.lights[self.view_light_set[j]]
                if not hemi.smooth:
                    continue
                G = hemi.G  # (d + t, d): d kernel rows, then the t tail rows
                self.smooth_offset[j] = at
                at += G.shape[0]
                for i in uniq:
                    ext[i].append(G @ base[i][rows])
                ext_cos.append(G @ cos_rows[rows])
        self.n_rows = sum(len(e) for e in ext_cos)
        if self.is_model:
            self.angular = {i: np.concatenate(ext[i], axis=0).astype(np.float32) for i in uniq}
        else:
            # A BTF's rows are per texel: texel-major (m, N) levels, so a texel's rows are contiguous.
            self.angular = None
            self.level0 = {i: np.ascontiguousarray(np.concatenate(ext[i], axis=0).T, dtype=np.float32) for i in uniq}
        self.cos_rows = np.concatenate(ext_cos).astype(np.float32)
        self.decode_matrix = YUV_TO_RGB.astype(np.float32)
        self.eps = EPS

    def planes(self, channel: int, levels: int) -> list[np.ndarray]:
        """The first ``levels`` mip levels of a channel's planes (:func:`mip_pyramid`; built only when asked:
        the raw BTF's would double its memory for filters that read level 0 alone)."""
        if levels <= 1:
            return [self.level0[channel]]
        return mip_pyramid(self.level0[channel], self.shape)[:levels]
