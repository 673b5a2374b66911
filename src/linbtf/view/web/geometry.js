// The material on a sphere or a cylinder, seen orthographically from the state's view direction
// and lit from its light direction (both in the world frame). The surface point whose normal is
// the world z axis has the world frame as its local frame, so it shows the flat patch's texture.
// Per pixel: the texel, and the rows and weights of the local (light, view) pair, or (smooth) the
// measured views and the local light from which the GPU computes the smooth model's weights.

import { fromAngles } from "linbtf-viewer/directions.js";

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const unit = (a) => { const n = Math.sqrt(dot(a, a)); return [a[0] / n, a[1] / n, a[2] / n]; };
const HALF_HEIGHT = 0.9;  // the cylinder's half length (radius 1)
// Texture repeats around and along, square texels: 4 around the equator (2 pi), as many along.
const TILES = { sphere: [4, 2], cylinder: [4, (4 * 2 * HALF_HEIGHT) / (2 * Math.PI)] };
// Image half-width in scene units: the sphere's radius, the cylinder's half-diagonal, plus a rim.
const MARGIN = { sphere: 1.08, cylinder: 1.05 * Math.hypot(1, HALF_HEIGHT) };

/**
 * The camera of a shape: per canvas pixel, the surface point's local light and view and its texel.
 *
 * @param {"sphere"|"cylinder"} shape
 * @param {number} size  canvas side in pixels
 * @param state  {light: [theta, phi], view: [theta, phi]}
 * @param {[number, number]} texSize  [w, h] of the texture
 * @returns {(px: number, py: number) => ({light, view, texel} | null)}  pixel (px, py) from the top-left;
 *   null off the shape, or where the point is lit from below its surface or unseen
 */
export function shapeCamera(shape, size, state, texSize) {
  const L = fromAngles(...state.light), V = fromAngles(...state.view);
  // Image axes: right = up x V with up = world y (world x when V is along y), then V x right.
  const up = Math.abs(V[1]) > 0.999 ? [1, 0, 0] : [0, 1, 0];
  const e1 = unit(cross(up, V)), e2 = cross(V, e1);
  const [tu, tv] = TILES[shape];
  const [w, h] = texSize;
  const margin = MARGIN[shape];
  return (px, py) => {
    const a = ((px + 0.5) / size * 2 - 1) * margin, b = (1 - (py + 0.5) / size * 2) * margin;
    const hit = shape === "sphere" ? sphereHit(a, b, e1, e2, V) : cylinderHit(a, b, e1, e2, V);
    if (!hit) return null;
    const { N, T, B, u, v } = hit;
    const light = [dot(L, T), dot(L, B), dot(L, N)], view = [dot(V, T), dot(V, B), dot(V, N)];
    if (light[2] <= 0 || view[2] <= 0) return null;  // lit from below the surface, or unseen
    const tx = Math.floor(fract(u * tu) * w), ty = Math.floor(fract(v * tv) * h);
    return { light: unit(light), view: unit(view), texel: [Math.min(w - 1, tx), Math.min(h - 1, ty)] };
  };
}

/**
 * Per-pixel data of a shape for renderer.js (four RGBA layers of ints and of floats):
 *   ints   0: rows 0-3, 1: rows 4-7, 2: (row 8, tx, ty, valid), 3: (smooth views 0-2, -)
 *   floats 0: weights 0-3, 1: weights 4-7, 2: (weight 8, light x, y, z), 3: (smooth view weights 0-2, -)
 *
 * @param {"sphere"|"cylinder"} shape
 * @param {number} size  canvas side in pixels
 * @param state  {light: [theta, phi], view: [theta, phi]}
 * @param terms  (light, view) => {rows[9], weights[9], views[3], viewWeights[3]}: up to 9 blended
 *   measured rows, and up to 3 measured views whose light weights the GPU computes (the smooth
 *   model's RBF light sets, SmoothPairInterpolator.shapeTerms; view weight 0: unused)
 * @param {[number, number]} texSize  [w, h] of the texture
 * @returns {{size, ints: Int32Array, floats: Float32Array}}
 */
export function shapePixels(shape, size, state, terms, texSize) {
  const at = shapeCamera(shape, size, state, texSize);
  const layer = size * size * 4;
  const ints = new Int32Array(4 * layer), floats = new Float32Array(4 * layer);
  for (let py = 0; py < size; py++) {
    for (let px = 0; px < size; px++) {
      const hit = at(px, py);
      if (!hit) continue;
      const { rows, weights, views, viewWeights } = terms(hit.light, hit.view);
      const o = (py * size + px) * 4;
      for (let k = 0; k < 4; k++) {
        ints[o + k] = rows[k]; ints[layer + o + k] = rows[4 + k];
        floats[o + k] = weights[k]; floats[layer + o + k] = weights[4 + k];
      }
      ints[2 * layer + o] = rows[8];
      ints[2 * layer + o + 1] = hit.texel[0];
      ints[2 * layer + o + 2] = hit.texel[1];
      ints[2 * layer + o + 3] = 1;
      floats[2 * layer + o] = weights[8];
      for (let k = 0; k < 3; k++) {
        floats[2 * layer + o + 1 + k] = hit.light[k];
        ints[3 * layer + o + k] = views[k];
        floats[3 * layer + o + k] = viewWeights[k];
      }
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
