// Interpolation between measured directions: the browser's copy of linbtf.render.directions.
//
// The weights are recomputed here from PairInterpolator.to_dict() with the same formulas as the
// Python code (README "Rendering"), so that the page and linbtf.render.texture() interpolate
// alike: the azimuthal-equidistant projection p = theta (cos phi, sin phi), barycentric weights
// in the Delaunay triangle holding p, and outside the triangles the nearest point of the nearest
// hull edge (the first of equally near edges wins).

// scipy's find_simplex accepts points this far outside a triangle (in barycentric units).
const INSIDE_EPS = 100 * Number.EPSILON;

/** Azimuthal-equidistant projection of a direction [x, y, z] (normalised here). */
export function project(v) {
  const n = Math.hypot(v[0], v[1], v[2]);
  const x = v[0] / n, y = v[1] / n, z = v[2] / n;
  const r = Math.hypot(x, y);
  const theta = Math.atan2(r, z);
  const s = r > 0 ? theta / r : 0;
  return [x * s, y * s];
}

/** Unit vector of polar angle theta and azimuth phi (degrees), the README's sample frame. */
export function fromAngles(thetaDeg, phiDeg) {
  const t = (thetaDeg * Math.PI) / 180, p = (phiDeg * Math.PI) / 180;
  return [Math.sin(t) * Math.cos(p), Math.sin(t) * Math.sin(p), Math.cos(t)];
}

/** [theta, phi] in degrees of a direction, phi in [-180, 180). */
export function toAngles(v) {
  const n = Math.hypot(v[0], v[1], v[2]);
  const theta = (Math.acos(Math.min(1, Math.max(-1, v[2] / n))) * 180) / Math.PI;
  let phi = (Math.atan2(v[1], v[0]) * 180) / Math.PI;
  if (phi >= 180) phi -= 360;
  return [theta, phi];
}

/** Barycentric weights over one hemisphere's measured directions (HemisphereInterpolator). */
export class HemisphereInterpolator {
  constructor(d) {
    this.points = d.points;
    this.triangles = d.triangles;
    this.hull = d.hull;
    this.grid = buildGrid(this.points, this.triangles);
  }

  /** [index[3], weight[3]] of a direction [x, y, z]. */
  weights(v) {
    const p = project(v);
    if (this.points.length === 1 || (this.triangles.length === 0 && this.hull.length === 0)) {
      return [[0, 0, 0], [1, 0, 0]];
    }
    const found = this.findTriangle(p);
    if (found) return found;
    return this.toBoundary(p);
  }

  findTriangle(p) {
    const g = this.grid;
    if (!g) return null;
    const cx = Math.floor((p[0] - g.x0) / g.step), cy = Math.floor((p[1] - g.y0) / g.step);
    if (cx < 0 || cy < 0 || cx >= g.n || cy >= g.n) return null;
    for (const t of g.cells[cy * g.n + cx]) {
      const [i, j, k] = this.triangles[t];
      const b = barycentric(this.points[i], this.points[j], this.points[k], p);
      if (b[0] >= -INSIDE_EPS && b[1] >= -INSIDE_EPS && b[2] >= -INSIDE_EPS) {
        // As the Python code: clip rounding below zero, then renormalise.
        const c = b.map((x) => Math.max(0, x));
        const s = c[0] + c[1] + c[2];
        return [[i, j, k], [c[0] / s, c[1] / s, c[2] / s]];
      }
    }
    return null;
  }

  toBoundary(p) {
    let best = -1, bestGap = Infinity, bestT = 0;
    this.hull.forEach(([i, j], e) => {
      const a = this.points[i], b = this.points[j];
      const abx = b[0] - a[0], aby = b[1] - a[1];
      const apx = p[0] - a[0], apy = p[1] - a[1];
      const t = Math.min(1, Math.max(0, (apx * abx + apy * aby) / (abx * abx + aby * aby)));
      const gx = apx - t * abx, gy = apy - t * aby;
      const gap = gx * gx + gy * gy;
      if (gap < bestGap) { best = e; bestGap = gap; bestT = t; }
    });
    const [i, j] = this.hull[best];
    return [[i, j, 0], [1 - bestT, bestT, 0]];
  }
}

// Barycentric coordinates of p in triangle (a, b, c), with c as the origin (scipy's transform).
function barycentric(a, b, c, p) {
  const e1x = a[0] - c[0], e1y = a[1] - c[1], e2x = b[0] - c[0], e2y = b[1] - c[1];
  const det = e1x * e2y - e2x * e1y;
  const qx = p[0] - c[0], qy = p[1] - c[1];
  const b0 = (qx * e2y - e2x * qy) / det;
  const b1 = (e1x * qy - qx * e1y) / det;
  return [b0, b1, 1 - b0 - b1];
}

// A uniform grid over the projected points: each cell lists the triangles whose bounding box
// meets it, so that a query tests a handful of triangles (the sphere view asks per pixel).
function buildGrid(points, triangles) {
  if (triangles.length === 0) return null;
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const [x, y] of points) {
    x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
  }
  const n = Math.max(1, Math.min(64, Math.ceil(Math.sqrt(triangles.length))));
  const pad = 1e-9 + 1e-6 * Math.max(x1 - x0, y1 - y0);
  x0 -= pad; y0 -= pad;
  const step = (Math.max(x1 - x0, y1 - y0) + 2 * pad) / n;
  const cells = Array.from({ length: n * n }, () => []);
  const cell = (v, o) => Math.min(n - 1, Math.max(0, Math.floor((v - o) / step)));
  triangles.forEach((tri, t) => {
    const xs = tri.map((i) => points[i][0]), ys = tri.map((i) => points[i][1]);
    const ca = cell(Math.min(...xs) - pad, x0), cb = cell(Math.max(...xs) + pad, x0);
    const ra = cell(Math.min(...ys) - pad, y0), rb = cell(Math.max(...ys) + pad, y0);
    for (let r = ra; r <= rb; r++) for (let c = ca; c <= cb; c++) cells[r * n + c].push(t);
  });
  return { x0, y0, step, n, cells };
}

/** Rows and weights of (light, view) pairs over a sampling's measured pairs (PairInterpolator). */
export class PairInterpolator {
  constructor(d, light, view) {
    this.views = new HemisphereInterpolator(d.views);
    this.lights = d.lights.map((h) => new HemisphereInterpolator(h));
    this.viewLightSet = d.view_light_set;
    this.viewRows = d.view_rows;
    this.light = light; // (n, 3) measured directions, for nearest()
    this.view = view;
  }

  /** [rows[9], weight[9]]: slots 3a..3a+2 are the lights of the a-th interpolated view. */
  weights(light, view) {
    const [vi, vw] = this.views.weights(view);
    const rows = new Array(9).fill(0), weight = new Array(9).fill(0);
    for (let a = 0; a < 3; a++) {
      if (!(vw[a] > 0)) continue;
      const j = vi[a];
      const [li, lw] = this.lights[this.viewLightSet[j]].weights(light);
      for (let b = 0; b < 3; b++) {
        rows[3 * a + b] = this.viewRows[j][li[b]];
        weight[3 * a + b] = vw[a] * lw[b];
      }
    }
    return [rows, weight];
  }

  /** The measured row nearest to (light, view): the largest sum of dot products. */
  nearest(light, view) {
    const l = normalise(light), v = normalise(view);
    let best = 0, bestDot = -Infinity;
    for (let r = 0; r < this.light.length; r++) {
      const a = this.light[r], b = this.view[r];
      const d = l[0] * a[0] + l[1] * a[1] + l[2] * a[2] + v[0] * b[0] + v[1] * b[1] + v[2] * b[2];
      if (d > bestDot) { bestDot = d; best = r; }
    }
    return best;
  }
}

function normalise(v) {
  const n = Math.hypot(v[0], v[1], v[2]);
  return [v[0] / n, v[1] / n, v[2] / n];
}

// -- the smooth angular model: the browser's copy of linbtf.render.angular ----------------------
//
// Per light set, SmoothHemisphere.to_dict(): either {kind: "rbf", directions (d x 3), sigma, lambda,
// tail, G ((d + t) x d)} -- the weights of a light l over the measured lights are [k(l), p(l)] @ G with
// k_i(l) = exp(-|l - x_i|^2 / (2 sigma^2)) (the chord distance, |l - x|^2 = 2 - 2 l.x for unit
// vectors) and the tail p(l) of TAILS (angular.TAILS in Python: the terms x^a y^b z^c by their
// powers; a file without "tail" was written with the affine one) -- or {kind: "barycentric", points,
// triangles, hull}, the blend above (leave-one-out chose it, or the set is too small to smooth).
// Views are blended barycentrically, as in Python (SmoothPairInterpolator._groups).

/** The polynomial tails: powers [a, b, c] of x^a y^b z^c (linbtf.render.angular.TAILS). */
export const TAILS = {
  affine: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
  quadratic: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0], [1, 1, 0], [0, 2, 0]],
};

/** Dense weights of a direction over one light set's measured directions. */
export class SmoothHemisphere {
  constructor(d) {
    this.kind = d.kind;
    if (d.kind === "rbf") {
      this.directions = d.directions;
      this.sigma = d.sigma;
      this.lambda = d.lambda;
      this.tail = d.tail === undefined ? "affine" : d.tail;
      this.powers = TAILS[this.tail];
      if (this.powers === undefined) throw new Error(`unknown smooth tail ${JSON.stringify(d.tail)}`);
      this.G = d.G;
    } else if (d.kind === "barycentric") {
      this.bary = new HemisphereInterpolator(d);
    } else {
      throw new Error(`unknown smooth light set kind ${JSON.stringify(d.kind)}`);
    }
    this.size = d.kind === "rbf" ? d.directions.length : d.points.length;
  }

  /** Float64Array(d): f(v) = sum_i w[i] F[i]; they sum to 1 and may be negative (rbf). */
  weights(v) {
    const d = this.size, out = new Float64Array(d);
    if (this.kind === "barycentric") {
      const [index, w] = this.bary.weights(v);
      for (let k = 0; k < 3; k++) out[index[k]] += w[k];
      return out;
    }
    const q = normalise(v), x = this.directions, G = this.G;
    const s2 = 2 * this.sigma * this.sigma;
    const t = this.powers.length, basis = new Float64Array(d + t);
    for (let i = 0; i < d; i++) {
      const chord2 = Math.max(2 - 2 * (q[0] * x[i][0] + q[1] * x[i][1] + q[2] * x[i][2]), 0);
      basis[i] = Math.exp(-chord2 / s2);
    }
    for (let k = 0; k < t; k++) {
      const [a, b, c] = this.powers[k];
      basis[d + k] = q[0] ** a * q[1] ** b * q[2] ** c;
    }
    for (let i = 0; i < d + t; i++) {
      const b = basis[i], row = G[i];
      if (b === 0) continue;
      for (let j = 0; j < d; j++) out[j] += b * row[j];
    }
    return out;
  }
}

/** Rows and weights of (light, view) pairs under the smooth model (SmoothPairInterpolator). */
export class SmoothPairInterpolator {
  /**
   * @param pairs  the PairInterpolator above (views, view rows and light sets)
   * @param sets   [SmoothHemisphere.to_dict()] one per light set of pairs
   */
  constructor(pairs, sets) {
    if (sets.length !== pairs.lights.length) {
      throw new Error(`${sets.length} smooth light sets for ${pairs.lights.length} light sets`);
    }
    this.pairs = pairs;
    this.lights = sets.map((s) => new SmoothHemisphere(s));
  }

  /** [rows, weights]: every measured light of the (up to 3) blended views, weight = view w x light w. */
  weights(light, view) {
    const p = this.pairs;
    let vi = [0], vw = [1];
    if (p.viewRows.length > 1) [vi, vw] = p.views.weights(view);
    const rows = [], weight = [];
    for (let a = 0; a < vi.length; a++) {
      if (!(vw[a] > 0)) continue;
      const j = vi[a], r = p.viewRows[j];
      const w = this.lights[p.viewLightSet[j]].weights(light);
      for (let k = 0; k < r.length; k++) { rows.push(r[k]); weight.push(vw[a] * w[k]); }
    }
    return [rows, weight];
  }

  /**
   * The same weights split for the GPU (geometry.js shapePixels, renderer.js): the views whose light set
   * keeps the barycentric blend as (up to 9) rows and weights, the views of RBF light sets as (view,
   * view weight) slots whose light weights [k(l), p(l)] @ G the fragment shader computes.
   */
  shapeTerms(light, view) {
    const p = this.pairs;
    let vi = [0], vw = [1];
    if (p.viewRows.length > 1) [vi, vw] = p.views.weights(view);
    const rows = new Array(9).fill(0), weights = new Array(9).fill(0);
    const views = [0, 0, 0], viewWeights = [0, 0, 0];
    for (let a = 0; a < vi.length; a++) {
      if (!(vw[a] > 0)) continue;
      const j = vi[a], h = this.lights[p.viewLightSet[j]];
      if (h.kind === "rbf") {
        views[a] = j;
        viewWeights[a] = vw[a];
        continue;
      }
      const [li, lw] = h.bary.weights(light);
      for (let b = 0; b < 3; b++) {
        rows[3 * a + b] = p.viewRows[j][li[b]];
        weights[3 * a + b] = vw[a] * lw[b];
      }
    }
    return { rows, weights, views, viewWeights };
  }
}
