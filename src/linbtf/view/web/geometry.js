// The material on a sphere or a cylinder, seen orthographically from the state's view direction
// and lit from its light direction (both in the world frame). The surface point whose normal is
// the world z axis has the world frame as its local frame, so it shows the flat patch's texture.
// Per pixel: the texel, and the rows and weights of the local (light, view) pair.

import { fromAngles } from "linbtf-viewer/directions.js";

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const unit = (a) => { const n = Math.hypot(...a); return a.map((x) => x / n); };
const HALF_HEIGHT = 0.9;  // the cylinder's half length (radius 1)
// Texture repeats around and along, square texels: 4 around the equator (2 pi), as many along.
const TILES = { sphere: [4, 2], cylinder: [4, (4 * 2 * HALF_HEIGHT) / (2 * Math.PI)] };
// Image half-width in scene units: the sphere's radius, the cylinder's half-diagonal, plus a rim.
const MARGIN = { sphere: 1.08, cylinder: 1.05 * Math.hypot(1, HALF_HEIGHT) };

/**
 * @param {"sphere"|"cylinder"} shape
 * @param {number} size  canvas side in pixels
 * @param state  {light: [theta, phi], view: [theta, phi]}
 * @param interp PairInterpolator of directions.js
 * @param {[number, number]} texSize  [w, h] of the texture
 * @returns {{size, ints: Int32Array, floats: Float32Array}} three layers each (renderer.js)
 */
export function shapePixels(shape, size, state, interp, texSize) {
  const L = fromAngles(...state.light), V = fromAngles(...state.view);
  // Image axes: right = up x V with up = world y (world x when V is along y), then V x right.
  const up = Math.abs(V[1]) > 0.999 ? [1, 0, 0] : [0, 1, 0];
  const e1 = unit(cross(up, V)), e2 = cross(V, e1);
  const layer = size * size * 4;
  const ints = new Int32Array(3 * layer), floats = new Float32Array(3 * layer);
  const [tu, tv] = TILES[shape];
  const [w, h] = texSize;
  const margin = MARGIN[shape];
  for (let py = 0; py < size; py++) {
    for (let px = 0; px < size; px++) {
      const a = ((px + 0.5) / size * 2 - 1) * margin, b = (1 - (py + 0.5) / size * 2) * margin;
      const hit = shape === "sphere" ? sphereHit(a, b, e1, e2, V) : cylinderHit(a, b, e1, e2, V);
      if (!hit) continue;
      const { N, T, B, u, v } = hit;
      const l = [dot(L, T), dot(L, B), dot(L, N)], vv = [dot(V, T), dot(V, B), dot(V, N)];
      if (l[2] <= 0 || vv[2] <= 0) continue;  // lit from below the surface, or unseen
      const [rows, weight] = interp.weights(l, vv);
      const o = (py * size + px) * 4;
      for (let k = 0; k < 4; k++) {
        ints[o + k] = rows[k]; ints[layer + o + k] = rows[4 + k];
        floats[o + k] = weight[k]; floats[layer + o + k] = weight[4 + k];
      }
      const tx = Math.floor(fract(u * tu) * w), ty = Math.floor(fract(v * tv) * h);
      ints[2 * layer + o] = rows[8];
      ints[2 * layer + o + 1] = Math.min(w - 1, tx);
      ints[2 * layer + o + 2] = Math.min(h - 1, ty);
      ints[2 * layer + o + 3] = 1;
      floats[2 * layer + o] = weight[8];
    }
  }
  return { size, ints, floats };
}

const fract = (x) => x - Math.floor(x);

// Unit sphere, longitude about world y: N = (cos lat sin lon, sin lat, cos lat cos lon),
// tangent along increasing longitude, bitangent N x T (world x, y at lon = lat = 0).
function sphereHit(a, b, e1, e2, V) {
  const r2 = a * a + b * b;
  if (r2 >= 1) return null;
  const c = Math.sqrt(1 - r2);
  const N = [0, 1, 2].map((i) => a * e1[i] + b * e2[i] + c * V[i]);
  const lat = Math.asin(Math.max(-1, Math.min(1, N[1])));
  const lon = Math.atan2(N[0], N[2]);
  const T = [Math.cos(lon), 0, -Math.sin(lon)];
  if (Math.cos(lat) < 1e-6) return null;  // the poles have no tangent frame
  const B = cross(N, T);
  return { N, T, B, u: lon / (2 * Math.PI) + 0.5, v: 0.5 - lat / Math.PI };
}

// Cylinder of radius 1 about world y, |y| <= HALF_HEIGHT: N = (sin lon, 0, cos lon), T along
// increasing longitude, B = world y. Texture (u, v) is 0 at the front point, as on the sphere.
function cylinderHit(a, b, e1, e2, V) {
  const o = [0, 1, 2].map((i) => a * e1[i] + b * e2[i] + 4 * V[i]);
  const d = [-V[0], -V[1], -V[2]];
  const qa = d[0] * d[0] + d[2] * d[2];
  if (qa < 1e-12) return null;
  const qb = 2 * (o[0] * d[0] + o[2] * d[2]), qc = o[0] * o[0] + o[2] * o[2] - 1;
  const disc = qb * qb - 4 * qa * qc;
  if (disc < 0) return null;
  const t = (-qb - Math.sqrt(disc)) / (2 * qa);
  const P = [0, 1, 2].map((i) => o[i] + t * d[i]);
  if (Math.abs(P[1]) > HALF_HEIGHT) return null;
  const N = [P[0], 0, P[2]];
  const lon = Math.atan2(N[0], N[2]);
  const T = [Math.cos(lon), 0, -Math.sin(lon)];
  return { N, T, B: [0, 1, 0], u: lon / (2 * Math.PI) + 0.5, v: -P[1] / (2 * HALF_HEIGHT) };
}
